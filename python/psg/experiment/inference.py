"""Train the inference model (inputs -> targets) on windows, with early stopping on a
validation split drawn from the training windows only (the test set is never seen).

    result = train_inference(train_windows, input_cols, target_cols, InferenceTrainConfig(...))
    pred = predict(result.model, test_windows[:, :, input_cols])   # (N, T, sum of target widths)

Windows are (N, T, F) of the joint, min-max scaled feature vector; ``input_cols`` and
``target_cols`` (sub-group -> columns) come from the dataset's groups. The loss is the
mean over target sub-groups of each group's MSE, so 90 marker coordinates do not drown
3 forces.
"""
from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
import torch

from psg.models.inference import InferenceConfig, InferenceModel
from psg.models.threads import torch_threads


@dataclass
class InferenceTrainConfig:
    preset: str = "paper"  # model preset in psg.models.inference.PRESETS ("paper", "authors_checkpoint", "quick")
    model_args: dict[str, Any] = field(default_factory=dict)  # overrides of the preset (hidden, cell, ...)
    max_epochs: int = 100  # upper bound on passes over the training windows
    # Mini-batches per epoch, drawn from reshuffled passes over the training split, so every training set,
    # small or large, gets the same optimiser steps and the cost is bounded (0 = one pass per epoch).
    batches_per_epoch: int = 0
    batch_size: int = 128  # windows per mini-batch
    lr: float = 1e-3  # Adam learning rate
    val_fraction: float = 0.1  # share of the training windows held out for early stopping
    patience: int = 10  # epochs without a validation improvement before stopping
    seed: int = 0  # seeds the weights, the validation split and the batch order
    device: str = "cpu"  # torch device
    threads: int = 0  # torch CPU threads; 0 = leave torch's setting


@dataclass
class InferenceResult:
    model: InferenceModel  # the weights of the best validation epoch
    model_config: InferenceConfig  # sizes and architecture
    history: list[dict[str, float]]  # per epoch: epoch, train_loss, val_loss
    best_epoch: int  # epoch whose weights were kept (1-based)
    config: dict[str, Any]  # the training config, for the run record


def _group_slices(target_cols: Mapping[str, Sequence[int]]) -> list[slice]:
    out, start = [], 0
    for cols in target_cols.values():
        out.append(slice(start, start + len(cols)))
        start += len(cols)
    return out


def _loss(pred: torch.Tensor, truth: torch.Tensor, slices: list[slice]) -> torch.Tensor:
    return torch.stack([((pred[..., s] - truth[..., s]) ** 2).mean() for s in slices]).mean()


def _epoch_batches(train_idx: np.ndarray, batch_size: int, n_batches: int, gen: torch.Generator) -> list[torch.Tensor]:
    """One epoch's mini-batches of training indices: one shuffled pass, or exactly ``n_batches``
    taken from as many reshuffled passes as that needs (the last partial batch of a pass is dropped)."""
    idx = torch.from_numpy(train_idx)
    if not n_batches:
        return list(idx[torch.randperm(len(idx), generator=gen)].split(batch_size))
    per_pass = max(1, len(idx) // batch_size)
    out: list[torch.Tensor] = []
    while len(out) < n_batches:
        full = idx[torch.randperm(len(idx), generator=gen)].split(batch_size)
        out.extend(full[:per_pass])
    return out[:n_batches]


def train_inference(
    windows: np.ndarray,
    input_cols: Sequence[int],
    target_cols: Mapping[str, Sequence[int]],
    cfg: InferenceTrainConfig | None = None,
) -> InferenceResult:
    """Fit an :class:`InferenceModel` to ``windows`` (N, T, F); see the module docstring."""
    cfg = cfg or InferenceTrainConfig()
    w = np.asarray(windows, dtype=np.float32)
    if w.ndim != 3 or len(w) < 2:
        raise ValueError(f"need at least 2 training windows (N, T, F), got shape {w.shape}")
    if not np.isfinite(w).all():
        raise ValueError("training windows hold NaN or inf; drop them first (episode_windows(drop_nan=True))")
    flat_targets = [c for cols in target_cols.values() for c in cols]
    groups = {"inputs": list(input_cols), "targets": {k: list(v) for k, v in target_cols.items()}}
    mcfg = InferenceConfig.from_groups(groups, cfg.preset, **cfg.model_args)
    with torch_threads(cfg.threads):
        return _fit(w, input_cols, target_cols, flat_targets, mcfg, cfg)


def _fit(w: np.ndarray, input_cols: Sequence[int], target_cols: Mapping[str, Sequence[int]],
         flat_targets: list[int], mcfg: InferenceConfig, cfg: InferenceTrainConfig) -> InferenceResult:
    rng = np.random.default_rng(cfg.seed)
    order = rng.permutation(len(w))
    n_val = min(max(1, int(round(cfg.val_fraction * len(w)))), len(w) - 1)
    val_idx, train_idx = order[:n_val], order[n_val:]
    x = torch.from_numpy(w[:, :, list(input_cols)])  # (N, T, I)
    y = torch.from_numpy(w[:, :, flat_targets])  # (N, T, O)
    dev = torch.device(cfg.device)
    x_val, y_val = x[val_idx].to(dev), y[val_idx].to(dev)
    slices = _group_slices(target_cols)

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        model = InferenceModel(mcfg).to(dev)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    gen = torch.Generator().manual_seed(cfg.seed)

    best_val, best_state, best_epoch, stale = math.inf, copy.deepcopy(model.state_dict()), 0, 0
    history: list[dict[str, float]] = []
    for epoch in range(1, cfg.max_epochs + 1):
        model.train()
        batches = _epoch_batches(train_idx, cfg.batch_size, cfg.batches_per_epoch, gen)
        total = 0.0
        for idx in batches:
            xb, yb = x[idx].to(dev), y[idx].to(dev)  # (B, T, I), (B, T, O)
            loss = _loss(model(xb), yb, slices)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        model.eval()
        with torch.no_grad():
            val = _loss(model(x_val), y_val, slices).item()
        history.append({"epoch": epoch, "train_loss": total / sum(len(b) for b in batches), "val_loss": val})
        if val < best_val:
            best_val, best_state, best_epoch, stale = val, copy.deepcopy(model.state_dict()), epoch, 0
        else:
            stale += 1
            if stale >= cfg.patience:
                break
    model.load_state_dict(best_state)
    model.eval()
    return InferenceResult(model, mcfg, history, best_epoch, asdict(cfg))


def predict(model: InferenceModel, inputs: np.ndarray, batch_size: int = 1024) -> np.ndarray:
    """Predicted targets (N, T, O) for input windows (N, T, I), in the model's (scaled) units."""
    model.eval()
    dev = next(model.parameters()).device
    x = torch.from_numpy(np.asarray(inputs, dtype=np.float32))
    outs = []
    with torch.no_grad():
        for xb in x.split(batch_size):
            outs.append(model(xb.to(dev)).cpu().numpy())
    return np.concatenate(outs).astype(np.float64) if outs else np.empty((0, x.shape[1], model.cfg.n_outputs))
