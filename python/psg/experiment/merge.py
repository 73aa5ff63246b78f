"""Merge experiment-A results of single seeds run side by side into one set of tables and comparisons.

    python -m psg.experiment.merge OUT_DIR REPORT_DIR_SEED0 REPORT_DIR_SEED1 ...

Run r of a condition depends only on its seed, so ``--runs 1 --seed s`` for several s in parallel gives
the same runs as one process with ``--runs n`` (on a machine with idle cores, in a fraction of the wall
time). The inputs must share every config field but ``seed`` and ``runs``. Writes OUT_DIR/results.json
(the runs of all inputs, tables, comparisons, windows) and OUT_DIR/summary.md (tables and comparisons;
the figures stay in the inputs' reports).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from .experiments import _table, comparisons_a
from .report import _comparison_lines, _md_table, _windows_lines

IGNORED = ("seed", "runs")  # the fields single-seed runs differ in


def merge(inputs: list[dict[str, Any]]) -> dict[str, Any]:
    """One experiment-A results.json from several (each a parsed results.json)."""
    if not inputs:
        raise ValueError("nothing to merge")
    inputs = sorted(inputs, key=lambda r: r["config"]["seed"])  # runs in seed order, as one process writes them
    if any(r["experiment"] != "a" for r in inputs):
        raise ValueError("only experiment A results can be merged")
    first = {k: v for k, v in inputs[0]["config"].items() if k not in IGNORED}
    for r in inputs[1:]:
        other = {k: v for k, v in r["config"].items() if k not in IGNORED}
        if other != first:
            diff = sorted(k for k in set(first) | set(other) if first.get(k) != other.get(k))
            raise ValueError(f"the results differ in config fields {diff}; only seed and runs may differ")
    groups: dict[str, Any] = {}
    for name, g in inputs[0]["result"]["groups"].items():
        records = [run for r in inputs for run in r["result"]["groups"][name]["runs"]]
        seen = [(run["condition"], run["seed"]) for run in records]
        if len(seen) != len(set(seen)):
            raise ValueError(f"{name}: a (condition, seed) pair appears twice; merge different seeds only")
        target_groups = list(g["table"][next(iter(g["table"]))])
        table = _table(records, target_groups)
        merged = {**g, "runs": records, "table": table, "comparisons": comparisons_a(table, records, target_groups)}
        if "by_scenario" in g:
            merged["by_scenario"] = {}
            for s, sg in g["by_scenario"].items():
                scen = [{**run, "nrmse": run["nrmse_by_scenario"][s]} for run in records]
                s_table = _table(scen, target_groups)
                merged["by_scenario"][s] = {
                    **sg,
                    "table": s_table,
                    "comparisons": comparisons_a(s_table, scen, target_groups),
                }
        groups[name] = merged
    config = dict(
        inputs[0]["config"],
        runs=sum(r["config"]["runs"] for r in inputs),
        seed=min(r["config"]["seed"] for r in inputs),
    )
    return {
        "experiment": "a",
        "data": inputs[0]["data"],
        "config": config,
        "seconds_each": [r["seconds"] for r in inputs],
        "merged_from": len(inputs),
        "feature_names": inputs[0]["feature_names"],
        "groups": inputs[0]["groups"],
        "result": {"groups": groups, "predictive": [p for r in inputs for p in r["result"]["predictive"]]},
    }


def summary(res: dict[str, Any]) -> str:
    lines = [
        f"# psg experiment A, merged from {res['merged_from']} runs",
        "",
        f"- data `{res['data']}`, preset `{res['config']['preset']}`, {res['config']['runs']} seeds; wall time of "
        f"each input {', '.join(f'{s:.0f} s' for s in res['seconds_each'])}",
        "",
    ]
    for name, g in res["result"]["groups"].items():
        groups = list(g["table"][next(iter(g["table"]))])
        lines += [f"## {name}", ""] + _md_table(g["table"], groups, g["truth"]) + [""]
        lines += _windows_lines(g["windows"]) + [""] + _comparison_lines(g["comparisons"], g["truth"]) + [""]
        for s, sg in g.get("by_scenario", {}).items():
            lines += [f"### {s} (the {name} models on its test windows)", ""]
            lines += _md_table(sg["table"], groups, sg["truth"]) + [""]
            lines += _comparison_lines(sg["comparisons"], sg["truth"]) + [""]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m psg.experiment.merge", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("out", help="directory for the merged results.json and summary.md")
    p.add_argument("inputs", nargs="+", help="REPORT_DIRs of experiment A runs that differ only in seed")
    a = p.parse_args(argv)
    try:
        loaded = [json.loads((Path(d) / "results.json").read_text()) for d in a.inputs]
        res = merge(loaded)
    except (OSError, ValueError, KeyError) as e:
        print(f"psg.experiment.merge: {e}", file=sys.stderr)
        return 2
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(res, indent=1) + "\n")
    (out / "summary.md").write_text(summary(res))
    print(out / "summary.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
