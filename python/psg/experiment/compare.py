"""Paired comparisons of two conditions, with a 95 % confidence interval and a verdict read from it.

Runs are paired by seed: run r of every condition has the same split, validation set, initial weights
and (where the sets allow) batch order, so the per-seed difference a_r - b_r removes what the seeds
share. The interval is a Student t-interval over the seeds' paired differences:
mean ± t(0.975, n - 1) · sd / sqrt(n). It describes the run-to-run variation of training (which is
what decides whether a user would see the effect again), not the sampling of the test windows.
NRMSE is an error, so a negative difference means ``a`` is better.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

from scipy import stats as scipy_stats

BETTER, WORSE, NO_DIFFERENCE = "better", "worse", "no difference shown"


def paired_t_interval(a: Sequence[float], b: Sequence[float], level: float = 0.95) -> tuple[float, list[float] | None]:
    """Mean of the paired differences a_i - b_i and its ``level`` t-interval ([lo, hi]; None for fewer than
    2 pairs, where no interval exists)."""
    if len(a) != len(b):
        raise ValueError(f"paired values need equal lengths, got {len(a)} and {len(b)}")
    if not len(a):
        raise ValueError("no pairs to compare")
    d = [float(x) - float(y) for x, y in zip(a, b)]
    if not all(math.isfinite(v) for v in d):
        raise ValueError("paired values must be finite")
    n = len(d)
    mean = sum(d) / n
    if n < 2:
        return mean, None
    sd = math.sqrt(sum((v - mean) ** 2 for v in d) / (n - 1))
    half = float(scipy_stats.t.ppf(0.5 + level / 2, n - 1)) * sd / math.sqrt(n)
    return mean, [mean - half, mean + half]


def verdict(ci: list[float] | None) -> str:
    """From the interval of (a - b) of an error: "better" if it lies below 0, "worse" above, else
    "no difference shown" (also when there is no interval)."""
    if ci is None:
        return NO_DIFFERENCE
    lo, hi = ci
    if hi < 0:
        return BETTER
    if lo > 0:
        return WORSE
    return NO_DIFFERENCE


def compare(
    table_runs: dict[str, dict[int, dict[str, float]]], a: str, b: str, groups: Sequence[str]
) -> list[dict[str, Any]]:
    """``table_runs``: condition -> seed -> group -> NRMSE. One comparison per group over the seeds both
    conditions ran: {a, b, group, n, diff_mean, ci95, verdict, method}."""
    seeds = sorted(set(table_runs[a]) & set(table_runs[b]))
    out = []
    for g in groups:
        diff, ci = paired_t_interval([table_runs[a][s][g] for s in seeds], [table_runs[b][s][g] for s in seeds])
        out.append(
            {
                "a": a,
                "b": b,
                "group": g,
                "n": len(seeds),
                "diff_mean": diff,
                "ci95": ci,
                "verdict": verdict(ci),
                "method": "paired t-interval over seeds",
            }
        )
    return out


def by_seed(records: list[dict[str, Any]], key: str = "nrmse") -> dict[str, dict[int, dict[str, float]]]:
    """Run records -> condition -> seed -> group -> value of ``key``."""
    out: dict[str, dict[int, dict[str, float]]] = {}
    for r in records:
        out.setdefault(r["condition"], {})[int(r["seed"])] = r[key]
    return out
