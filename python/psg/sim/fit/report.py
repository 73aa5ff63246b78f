"""The fit report: one row per parameter (value, identified or default, the data behind it,
a quality figure), and the round trip's per-feature comparison; rich tables on a terminal."""

from __future__ import annotations

import json
from typing import Any

from rich.console import Console
from rich.table import Table

from .estimate import Estimate


def _fmt(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        return f"{v:.5g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def print_estimates(estimates: list[Estimate], console: Console) -> None:
    t = Table(title="plant fit", show_lines=False)
    for col in ("parameter", "value", "status", "quality", "from"):
        t.add_column(col, overflow="fold")
    for e in estimates:
        status = ("fitted" if e.written else "measured (no plant key)") if e.identified else "default kept"
        t.add_row(e.key, _fmt(e.value), status, e.quality, e.basis)
    console.print(t)


def print_comparison(rows: list[dict], console: Console) -> None:
    t = Table(title="recorded vs re-emulated (per feature)")
    for col in ("feature", "mean rec", "mean emu", "|Δmean|/range", "std err", "range err", "lag1 rec", "lag1 emu"):
        t.add_column(col)
    for r in rows:
        t.add_row(
            r["feature"],
            f"{r['mean_rec']:.4g}",
            f"{r['mean_emu']:.4g}",
            f"{r['mean_err']:.1%}",
            f"{r['std_err']:.1%}",
            f"{r['range_err']:.1%}",
            f"{r['lag1_rec']:.3f}",
            f"{r['lag1_emu']:.3f}",
        )
    console.print(t)


def as_json(estimates: list[Estimate], rows: list[dict] | None) -> str:
    def clean(v: Any) -> Any:
        try:
            return float(v) if not isinstance(v, (list, str, bool, type(None), int)) else v
        except (TypeError, ValueError):
            return str(v)

    out = {
        "estimates": [
            {
                "key": e.key,
                "value": clean(e.value),
                "identified": e.identified,
                "written": e.written and e.identified,
                "basis": e.basis,
                "quality": e.quality,
            }
            for e in estimates
        ],
        "comparison": [{k: clean(v) for k, v in r.items()} for r in rows] if rows else None,
    }
    return json.dumps(out, indent=1, allow_nan=True)
