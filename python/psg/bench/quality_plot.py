"""``python -m psg.bench quality_plot RESULTS [RESULTS ...] --out quality.png``

Quality against minutes as a picture. Reads what ``python -m psg.bench gan_quality`` wrote (each
RESULTS is its ``OUT/results.json``, a saved ``--json`` output, or a directory holding a
``results.json``) and draws, per data set, the discriminative and the predictive score of every run's
snapshots against minutes: one thin line per run, the mean per model (and ``--best-of K``) as a thick
line with its points, issue 10's target as a dashed line and the published figures as dotted ones. The
means are also printed, one row per model and minute (a table, or one JSON object with ``--json``).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from psg import PsgError

METRICS = (("discriminative", "discriminative score"), ("predictive", "predictive score (MAE)"))


class ResultsError(PsgError, ValueError):
    """A file that is not a ``gan_quality`` result."""


def load_result(path: Path) -> dict[str, Any]:
    """One ``gan_quality`` result, checked for the fields the picture needs."""
    path = Path(path)
    if path.is_dir():
        path = path / "results.json"
    try:
        res = json.loads(path.read_text())
    except FileNotFoundError:
        raise ResultsError(f"{path}: no such file (give a gan_quality results.json or its directory)") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ResultsError(f"{path}: not JSON ({exc})") from None
    missing = [k for k in ("data", "model", "snapshots") if not isinstance(res, dict) or k not in res]
    if missing:
        raise ResultsError(f"{path}: not a gan_quality result (no {', '.join(missing)})")
    if not isinstance(res["snapshots"], list) or not res["snapshots"]:
        raise ResultsError(f"{path}: a gan_quality result without snapshots")
    for sn in res["snapshots"]:
        try:
            float(sn["minutes"]), float(sn["discriminative"]["mean"]), float(sn["predictive"]["mean"])
        except (KeyError, TypeError, ValueError):
            raise ResultsError(f"{path}: a snapshot without minutes and both scores' means: {sn!r}") from None
    res["_path"] = str(path)
    return res


def series_name(res: dict[str, Any]) -> str:
    """What a thick line stands for: the model, and K when the run kept the best of K seeds (or mixed them)."""
    best_of = res.get("best_of") or {}
    k = best_of.get("k", 1)
    return res["model"] + ("" if k < 2 else f", mix of {k}" if best_of.get("mix") else f", best of {k}")


def means(results: list[dict[str, Any]]) -> dict[tuple[str, str], dict[str, list[tuple[float, float, int]]]]:
    """{(data, series): {metric: [(minutes, mean over the runs that have that minute, how many runs)]}}."""
    acc: dict[tuple[str, str], dict[str, dict[float, list[float]]]] = defaultdict(
        lambda: {m: defaultdict(list) for m, _ in METRICS}
    )
    for res in results:
        for sn in res["snapshots"]:
            for m, _ in METRICS:
                acc[(res["data"], series_name(res))][m][float(sn["minutes"])].append(float(sn[m]["mean"]))
    return {
        key: {m: [(t, float(np.mean(v)), len(v)) for t, v in sorted(per.items())] for m, per in by.items()}
        for key, by in acc.items()
    }


def plot(results: list[dict[str, Any]], out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")  # files only, never a window
    import matplotlib.pyplot as plt

    datasets = sorted({r["data"] for r in results})
    series = sorted({series_name(r) for r in results})
    colour = {s: f"C{i}" for i, s in enumerate(series)}
    avg = means(results)
    fig, axes = plt.subplots(len(datasets), 2, figsize=(10, 3.6 * len(datasets)), squeeze=False)
    for row, data in enumerate(datasets):
        first = next(r for r in results if r["data"] == data)
        for col, (metric, label) in enumerate(METRICS):
            ax = axes[row][col]
            for res in (r for r in results if r["data"] == data):
                t = [sn["minutes"] for sn in res["snapshots"]]
                ax.plot(
                    t,
                    [sn[metric]["mean"] for sn in res["snapshots"]],
                    color=colour[series_name(res)],
                    lw=0.7,
                    alpha=0.35,
                )
            for s in series:
                if (data, s) in avg:
                    pts = avg[(data, s)][metric]
                    n = max(c for _, _, c in pts)
                    ax.plot(
                        [p[0] for p in pts],
                        [p[1] for p in pts],
                        "o-",
                        color=colour[s],
                        lw=2,
                        label=f"{s} (mean of {n})",
                    )
            target = (first.get("target") or {}).get(metric)
            if target is not None:
                ax.axhline(target, color="red", ls="--", lw=1, label=f"target {target:g}")
            for i, (who, pair) in enumerate((first.get("published") or {}).items()):
                value = pair[col] if pair else None
                if value is not None:
                    ax.axhline(value, color="grey", ls=(0, (1, 1 + i)), lw=1, label=f"{who} {value:g}")
            ax.set_title(f"{data}: {label}")
            ax.set_xlabel("minutes of training (wall time)")
            ax.set_ylabel(f"{metric} (lower is better)")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m psg.bench quality_plot", description=__doc__.split("\n\n")[1])
    p.add_argument("results", nargs="+", type=Path, help="gan_quality results.json files or their directories")
    p.add_argument("--out", type=Path, default=Path("quality.png"), help="the picture to write (PNG)")
    p.add_argument("--json", action="store_true", help="print the means as one JSON object instead of a table")
    a = p.parse_args(argv)
    try:
        results = [load_result(f) for f in a.results]
    except ResultsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    rows = [
        {"data": data, "series": s, "minutes": t, "runs": n, "discriminative": d, "predictive": pr}
        for (data, s), by in sorted(means(results).items())
        for (t, d, n), (_, pr, _) in zip(by["discriminative"], by["predictive"])
    ]
    figure = plot(results, a.out)
    if a.json:
        print(json.dumps({"means": rows, "figure": str(figure)}))
        return 0
    from rich.table import Table

    from psg.util.console import print_table

    t = Table(title=f"Quality against minutes, means over runs (figure: {figure})")
    for col in ("data", "model", "minutes", "runs", "disc", "pred"):
        t.add_column(col)
    for r in rows:
        t.add_row(
            r["data"],
            r["series"],
            f"{r['minutes']:g}",
            str(r["runs"]),
            f"{r['discriminative']:.3f}",
            f"{r['predictive']:.4f}",
        )
    print_table(t)
    return 0


if __name__ == "__main__":
    sys.exit(main())
