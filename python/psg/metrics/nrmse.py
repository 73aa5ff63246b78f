"""Normalised root-mean-square error, the paper's accuracy measure for the inference model.

NRMSE = RMSE / (max - min of the ground truth) x 100 %, computed over every element
(windows x steps x features) of one target sub-group, so a group is one number
(the paper's force NRMSE and marker NRMSE). Compute it in physical units: per-feature
min-max scaling changes the relative weight of the features inside a group.
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np


def nrmse(prediction: np.ndarray, truth: np.ndarray) -> float:
    """NRMSE in % of one group: any matching shapes, e.g. (N, T, F)."""
    pred = np.asarray(prediction, dtype=np.float64)
    true = np.asarray(truth, dtype=np.float64)
    if pred.shape != true.shape:
        raise ValueError(f"prediction {pred.shape} and ground truth {true.shape} differ in shape")
    if true.size == 0:
        raise ValueError("NRMSE of an empty array is undefined")
    if not (np.isfinite(pred).all() and np.isfinite(true).all()):
        raise ValueError("NRMSE needs finite values: prediction or ground truth holds NaN or inf")
    span = float(true.max() - true.min())
    if span <= 0.0:
        raise ValueError(f"the ground truth is constant ({true.flat[0]!r}): its range is 0, NRMSE is undefined")
    rmse = float(np.sqrt(np.mean((pred - true) ** 2)))
    return 100.0 * rmse / span


def nrmse_by_group(
    prediction: np.ndarray,
    truth: np.ndarray,
    groups: Mapping[str, Sequence[int]],
) -> dict[str, float]:
    """NRMSE in % per target sub-group; ``groups`` maps a name to its column indices
    along the last axis of ``prediction`` / ``truth``."""
    pred = np.asarray(prediction)
    true = np.asarray(truth)
    if pred.shape != true.shape:
        raise ValueError(f"prediction {pred.shape} and ground truth {true.shape} differ in shape")
    out = {}
    for name, cols in groups.items():
        cols = list(cols)
        if not cols:
            raise ValueError(f"target group {name!r} has no columns")
        if min(cols) < -pred.shape[-1] or max(cols) >= pred.shape[-1]:
            raise ValueError(f"target group {name!r} names columns {cols} outside 0..{pred.shape[-1] - 1}")
        out[name] = nrmse(pred[..., cols], true[..., cols])
    return out
