"""One condition = one training set: fit the inference model, score it on the test set."""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np

import psg.augment as A
from psg.experiment.inference import InferenceTrainConfig, predict, train_inference
from psg.metrics.nrmse import nrmse_by_group, observed_count

from . import resume
from .data import Prepared, Windows
from .scored import Scored


def inference_config(cfg: Any, seed: int) -> InferenceTrainConfig:
    """The experiment's inference training config for run ``seed``: every condition of a run gets the same
    seed, hence the same initial weights and, where the sets allow, the same batch order."""
    return replace(cfg.inference, seed=seed, device=cfg.device, threads=cfg.threads)


def fit_and_score(p: Prepared, train_x: np.ndarray, cfg: Any, seed: int, condition: str) -> Scored:
    """Train on ``train_x`` (n, T, F) physical units, stop early on the shared real validation windows;
    NRMSE per target group over the observed test values, in physical units.
    A condition finished before an interruption is read back (see :mod:`.resume`)."""
    return resume.scored(condition, seed, train_x, lambda: _fit_and_score(p, train_x, cfg, seed, condition))


def _fit_and_score(p: Prepared, train_x: np.ndarray, cfg: Any, seed: int, condition: str) -> Scored:
    t0 = time.perf_counter()
    scaled = p.scaler.transform(train_x)
    result = train_inference(
        scaled, p.input_cols, p.target_cols, inference_config(cfg, seed), val=p.scaler.transform(p.val.x)
    )
    test_scaled = p.scaler.transform(p.test.x)
    pred = predict(result.model, test_scaled[:, :, p.input_cols])  # (n, T, O) scaled
    full = test_scaled.copy()
    cols = [c for g in p.target_cols.values() for c in g]
    full[:, :, cols] = pred
    physical = p.scaler.inverse_transform(full)
    scores = nrmse_by_group(physical, p.test.x, p.target_cols)
    record = {
        "condition": condition,
        "seed": seed,
        "train_windows": int(len(train_x)),
        "val_windows": int(len(p.val)),
        "test_windows": int(len(p.test)),
        "observed": observed_count(p.test.x, p.target_cols),  # test values behind each NRMSE
        "epochs": len(result.history),
        "best_epoch": result.best_epoch,
        "seconds": round(time.perf_counter() - t0, 2),
        "nrmse": scores,
        "val_loss": [round(h["val_loss"], 6) for h in result.history],  # the validation curve, per epoch
        "train_loss": [round(h["train_loss"], 6) for h in result.history],
    }
    return Scored(scores, record, physical)


def augmented(p: Prepared, base: Windows, method: str, seed: int) -> np.ndarray:
    """Base windows plus one augmented copy (ratio 1), in physical units.

    Labels are the scenario; partners are never overlapping windows of the same
    episode; the transform runs on the [0, 1]-scaled windows (see psg.augment)."""
    ctx = A.context_from_groups(
        p.feature_names, p.units, p.groups, labels=base.scenario.astype(str), episode=base.episode, start=base.start
    )
    rng = np.random.default_rng([seed, A.METHODS.index(method)])
    scaled = p.scaler.transform(base.x)
    copy = p.scaler.inverse_transform(A.apply(method, scaled, rng, ctx))
    return np.concatenate([base.x, copy])


def summarise(values: list[float]) -> dict[str, Any]:
    arr = np.asarray(values, dtype=np.float64)
    return {
        "mean": float(arr.mean()),
        "std": float(arr.std(ddof=1)) if len(arr) > 1 else 0.0,
        "values": [float(v) for v in arr],
    }
