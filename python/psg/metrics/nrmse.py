"""Normalised root-mean-square error, the paper's accuracy measure for the inference model.

NRMSE = RMSE / (max - min of the ground truth) x 100 %, computed over every element
(windows x steps x features) of one target sub-group, so a group is one number
(the paper's force NRMSE and marker NRMSE). Compute it in physical units: per-feature
min-max scaling changes the relative weight of the features inside a group.

A NaN in the ground truth is a value that was not observed (an occluded marker, a stale
load cell): it is left out of the RMSE and of the range, so NRMSE is over the observed
values only (:func:`observed_count` says how many).
"""

from __future__ import annotations

import warnings
from typing import Mapping, Sequence

import numpy as np


def nrmse(prediction: np.ndarray, truth: np.ndarray) -> float:
    """NRMSE in % of one group over the observed (non-NaN) ground truth: any matching shapes, e.g. (N, T, F)."""
    pred = np.asarray(prediction, dtype=np.float64)
    true = np.asarray(truth, dtype=np.float64)
    if pred.shape != true.shape:
        raise ValueError(f"prediction {pred.shape} and ground truth {true.shape} differ in shape")
    if true.size == 0:
        raise ValueError("NRMSE of an empty array is undefined")
    if np.isinf(true).any():
        raise ValueError("NRMSE needs finite values: the ground truth holds inf")
    seen = ~np.isnan(true)
    if not seen.any():
        raise ValueError("NRMSE is undefined: no ground-truth value is observed (all NaN)")
    if not np.isfinite(pred[seen]).all():
        raise ValueError("NRMSE needs finite values: the prediction holds NaN or inf where the truth is observed")
    p, t = pred[seen], true[seen]
    span = float(t.max() - t.min())
    if span <= 0.0:
        raise ValueError(f"the ground truth is constant ({t[0]!r}): its range is 0, NRMSE is undefined")
    rmse = float(np.sqrt(np.mean((p - t) ** 2)))
    return 100.0 * rmse / span


def observed_count(truth: np.ndarray, groups: Mapping[str, Sequence[int]]) -> dict[str, int]:
    """Per target sub-group, how many ground-truth values (elements) are observed, i.e. not NaN."""
    true = np.asarray(truth)
    return {name: int((~np.isnan(true[..., list(cols)])).sum()) for name, cols in groups.items()}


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


# A group whose signal is below this many noise standard deviations is "essentially noise":
# its NRMSE measures the sensor's noise and drift, not the model.
MIN_SIGNAL_TO_NOISE = 3.0


def truth_quality(truth: np.ndarray, episodes: np.ndarray | None = None) -> dict[str, float | bool]:
    """How much of one group's ground truth (N, T, F) windows, time on axis 1, is signal.

    The white-noise std is estimated per feature from second differences along time (robustly, by
    their MAD) and pooled over the group's features:
    ``noise_std``. ``signal_to_noise`` = signal_std / noise_std, signal variance = total minus noise.
    ``floor_nrmse`` is the NRMSE in % of a perfect prediction of the noise-free signal
    (noise_std / range), the best any model can score; ``constant_nrmse`` that of the best constant
    (each feature's mean), what a model that learnt nothing scores. The range is pooled over the
    group's features, as NRMSE's is, so for markers it is mostly the spread between their positions,
    not their motion. With ``episodes`` (N,), one id per window, the signal variance is taken within
    each episode: a sensor offset that differs between recordings (a load cell's bias drift) is not
    signal a model could predict. ``meaningful`` is False below :data:`MIN_SIGNAL_TO_NOISE`: NRMSE then measures
    the sensor's noise and drift more than the model.
    """
    true = np.asarray(truth, dtype=np.float64)
    if true.ndim != 3 or true.shape[1] < 3 or true.size == 0:
        raise ValueError(f"need (N, T >= 3, F) windows to estimate the noise, got shape {true.shape}")
    if np.isinf(true).any():
        raise ValueError("ground truth holds inf")
    if np.isnan(true).all(axis=(0, 1)).any():
        raise ValueError("a feature of the ground truth has no observed value")
    # Second differences x[t+1] - 2 x[t] + x[t-1] cancel a smooth signal up to its curvature; on white
    # noise their variance is 6 sigma^2. MAD * 1.4826 is a robust std (a step or a contact barely moves it).
    diff = np.diff(true, n=2, axis=1).reshape(-1, true.shape[2])  # (N * (T - 2), F); NaN where a step is missing
    if np.isnan(diff).all(axis=0).any():
        raise ValueError("a feature of the ground truth never has three observed steps in a row")
    mad = np.nanmedian(np.abs(diff - np.nanmedian(diff, axis=0)), axis=0)
    noise_var = float(np.mean((1.4826 * mad) ** 2 / 6.0))
    total_var = float(np.mean(np.nanvar(true.reshape(-1, true.shape[2]), axis=0)))
    within_var = total_var
    if episodes is not None:
        ep = np.asarray(episodes)
        if ep.shape != (len(true),):
            raise ValueError(f"episodes must hold one id per window ({len(true)}), got shape {ep.shape}")
        with warnings.catch_warnings():  # a feature never observed in one episode adds no variance there
            warnings.simplefilter("ignore", RuntimeWarning)
            within_var = float(
                sum(
                    (ep == e).sum()
                    * np.mean(np.nan_to_num(np.nanvar(true[ep == e].reshape(-1, true.shape[2]), axis=0)))
                    for e in np.unique(ep)
                )
                / len(ep)
            )
    signal_var = max(within_var - noise_var, 0.0)
    span = float(np.nanmax(true) - np.nanmin(true))
    noise_std = float(np.sqrt(noise_var))
    if noise_var > 0:
        snr = float(np.sqrt(signal_var / noise_var))
    else:  # noise-free: any variation is signal; a constant has none
        snr = float("inf") if signal_var > 0 else 0.0

    def pct(v: float) -> float:
        return 100.0 * v / span if span > 0 else float("inf")

    return {
        "range": span,
        "signal_std": float(np.sqrt(signal_var)),
        "noise_std": noise_std,
        "signal_to_noise": snr,
        "floor_nrmse": pct(noise_std),
        "constant_nrmse": pct(float(np.sqrt(total_var))),
        "meaningful": bool(snr >= MIN_SIGNAL_TO_NOISE),
    }


def truth_quality_by_group(
    truth: np.ndarray, groups: Mapping[str, Sequence[int]], episodes: np.ndarray | None = None
) -> dict[str, dict[str, float | bool]]:
    """:func:`truth_quality` per target sub-group (name -> column indices along the last axis)."""
    true = np.asarray(truth)
    return {name: truth_quality(true[..., list(cols)], episodes) for name, cols in groups.items()}
