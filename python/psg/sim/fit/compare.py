"""Recorded against re-emulated: per feature mean, std, range and lag-1 autocorrelation."""

from __future__ import annotations

import numpy as np


def lag1(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    if len(x) < 3 or np.std(x) == 0:
        return float("nan")
    return float(np.corrcoef(x[:-1], x[1:])[0, 1])


def feature_stats(episodes: list[np.ndarray]) -> dict[str, np.ndarray]:
    """Per column, over all episodes' rows: mean, std, range (p99.5 - p0.5, robust to spikes)
    and lag-1 autocorrelation (the mean over episodes)."""
    x = np.concatenate(episodes)
    lo, hi = np.nanpercentile(x, 0.5, axis=0), np.nanpercentile(x, 99.5, axis=0)
    ac = np.nanmean([[lag1(e[:, j]) for j in range(e.shape[1])] for e in episodes], axis=0)
    return {"mean": np.nanmean(x, axis=0), "std": np.nanstd(x, axis=0), "range": hi - lo, "lag1": ac}


def compare(recorded: list[np.ndarray], emulated: list[np.ndarray], names: list[str]) -> list[dict]:
    """One row per feature: both statistics and the errors the round trip is judged by: mean
    error over the recorded range, std and range relative errors, lag-1 absolute difference."""
    a, b = feature_stats(recorded), feature_stats(emulated)
    rows = []
    for j, n in enumerate(names):
        rng = a["range"][j] if a["range"][j] > 0 else np.nan
        rows.append(
            {
                "feature": n,
                "mean_rec": a["mean"][j],
                "mean_emu": b["mean"][j],
                "mean_err": abs(b["mean"][j] - a["mean"][j]) / rng,
                "std_err": abs(b["std"][j] / a["std"][j] - 1) if a["std"][j] > 0 else np.nan,
                "range_err": abs(b["range"][j] / a["range"][j] - 1) if a["range"][j] > 0 else np.nan,
                "lag1_rec": a["lag1"][j],
                "lag1_emu": b["lag1"][j],
                "lag1_diff": abs(b["lag1"][j] - a["lag1"][j]),
            }
        )
    return rows
