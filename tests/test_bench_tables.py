"""Every ``python -m psg.bench NAME`` table stays one line a row when stdout is a pipe or a file.

rich assumes 80 columns when stdout is not a terminal and wraps wider tables, splitting a row over
several lines; the benches print through ``psg.util.console.console()``, which widens a piped console.
Each bench runs here at a tiny size with its output captured (not a tty), and every row it added
must come out whole on exactly one body line of the table, every title on one line.
"""

from __future__ import annotations

import importlib
import json
import pkgutil
from pathlib import Path

import pytest
import rich.console
import rich.table

import psg.bench
from _dataset_util import synthetic


def _quality_result(tmp: Path) -> Path:
    """A ``gan_quality`` results.json with the fields ``quality_plot`` reads (two snapshots)."""
    snap = [
        {"minutes": m, "discriminative": {"mean": d}, "predictive": {"mean": 0.1}} for m, d in ((2, 0.3), (15, 0.1))
    ]
    res = {"data": "sines", "model": "timegan", "snapshots": snap, "target": {"discriminative": 0.05}}
    (tmp / "results.json").write_text(json.dumps(res))
    return tmp / "results.json"


# The smallest run of each bench that still prints its whole table (tmp: a scratch directory).
TINY_ARGS = {
    "collect": lambda tmp: ["--cpu-seconds", "1"],
    "decode": lambda tmp: ["--frames", "2000", "--python-frames", "200", "--repeats", "1"],
    "dtw": lambda tmp: ["--pairs", "5", "--repeats", "1", "--oracle-pairs", "2", "--aug-windows", "5"],
    "gan": lambda tmp: ["--models", "timegan", "--presets", "tiny", "--steps", "1"],
    "gan_quality": lambda tmp: [
        *("--data", str(synthetic(tmp / "ds", lengths=(60, 60))[0]), "--model", "timegan", "--preset", "tiny"),
        *("--budget-minutes", "0.01", "--snapshots", "--runs", "1", "--disc-iterations", "1"),
        *("--pred-iterations", "1", "--out", str(tmp / "gq")),
    ],
    "inference": lambda tmp: ["--presets", "quick", "--steps", "1"],
    "quality_plot": lambda tmp: [str(_quality_result(tmp)), "--out", str(tmp / "quality.png")],
    "sampler": lambda tmp: ["--rate", "200", "--seconds", "0.3"],
    "sim": lambda tmp: ["--seconds", "2", "--plant-steps", "1000"],
}


def test_every_bench_has_a_tiny_run():
    benches = {m.name for m in pkgutil.iter_modules(psg.bench.__path__) if not m.name.startswith("_")}
    assert benches == set(TINY_ARGS), "add the new bench to TINY_ARGS so that its table is checked"


@pytest.mark.parametrize("name", sorted(TINY_ARGS))
def test_bench_table_rows_are_not_wrapped_when_piped(name, tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("COLUMNS", raising=False)  # what a pipe gives: no terminal width to go by
    printed: list[rich.table.Table] = []
    real_print = rich.console.Console.print

    def print_(self, *objects, **kwargs):
        printed.extend(o for o in objects if isinstance(o, rich.table.Table))
        return real_print(self, *objects, **kwargs)

    monkeypatch.setattr(rich.console.Console, "print", print_)
    assert importlib.import_module(f"psg.bench.{name}").main(TINY_ARGS[name](tmp_path)) == 0
    lines = capsys.readouterr().out.splitlines()
    shown = "\n".join(lines)
    assert printed, f"{name} printed no table"
    header_lines = [ln for ln in lines if ln.startswith("┃")]  # rich's default box: heavy header, light body
    body_lines = [ln for ln in lines if ln.startswith("│")]
    assert len(header_lines) == len(printed), shown
    assert len(body_lines) == sum(t.row_count for t in printed), shown
    for table in printed:
        assert any(ln.strip() == str(table.title) for ln in lines), f"title {table.title!r} wrapped:\n{shown}"
        for cells in zip(*(list(col.cells) for col in table.columns)):  # "…": a cell squeezed, not wrapped
            assert any(all(str(c) in ln for c in cells) for ln in body_lines), f"row {cells} cut:\n{shown}"
