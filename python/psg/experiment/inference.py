"""Train the inference model (inputs -> targets) on windows, with early stopping on a
validation set of real windows that the caller holds out (the experiments give every
condition the same one), or, without one, a split of the training windows.

    result = train_inference(train_windows, input_cols, target_cols, InferenceTrainConfig(...), val=val_windows)
    pred = predict(result.model, test_windows[:, :, input_cols])   # (N, T, sum of target widths)

Windows are (N, T, F) of the joint, min-max scaled feature vector; ``input_cols`` and
``target_cols`` (sub-group -> columns) come from the dataset's groups. The loss is the
mean over target sub-groups of each group's MSE, so 90 marker coordinates do not drown
3 forces. A NaN target (an occluded marker, a stale load cell) is masked: it adds nothing
to the loss or its gradient. Inputs must be finite (windows missing an input are dropped
before training).

The protocol (chosen by measurement on emulator data, see docs/experiments.md): AdamW,
a linear warm-up then cosine decay of the learning rate over the whole step budget,
gradient-norm clipping, and early stopping that restores the best validation weights.
"""

from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
import torch

from psg.models.fused_rnn import use_fused_rnn
from psg.models.inference import InferenceConfig, InferenceModel
from psg.models.optim import fast_adam_options
from psg.models.threads import torch_threads

SCHEDULES = ("constant", "cosine", "plateau")


@dataclass
class InferenceTrainConfig:
    preset: str = "paper"  # model preset in psg.models.inference.PRESETS ("paper", "authors_checkpoint", "quick")
    model_args: dict[str, Any] = field(default_factory=dict)  # overrides of the preset (hidden, cell, ...)
    max_epochs: int = 100  # upper bound on epochs; with batches_per_epoch it fixes the step budget
    # Mini-batches per epoch, drawn from reshuffled passes over the training windows, so every training set,
    # small or large, gets the same optimiser steps and the cost is bounded (0 = one pass per epoch).
    batches_per_epoch: int = 0
    batch_size: int = 128  # windows per mini-batch
    lr: float = 1e-3  # peak learning rate (after the warm-up)
    weight_decay: float = 0.0  # AdamW's decoupled weight decay (0 = plain Adam steps)
    schedule: str = "cosine"  # "constant"; "cosine": decay to min_lr_ratio * lr at the budget's end; "plateau"
    warmup_epochs: float = 2.0  # linear warm-up from 0 to lr over this many epochs (0 = none)
    min_lr_ratio: float = 0.02  # cosine: final lr / peak lr
    plateau_factor: float = 0.5  # plateau: lr multiplier after plateau_patience epochs without improvement
    plateau_patience: int = 3  # plateau: epochs without a validation improvement before the lr is cut
    grad_clip: float = 1.0  # max global gradient norm per step (0 = no clipping)
    val_fraction: float = 0.1  # share of the training windows held out when no validation set is given
    patience: int = 10  # epochs without a validation improvement before stopping (best weights restored)
    seed: int = 0  # seeds the weights, the validation split and the batch order
    device: str = "cpu"  # torch device
    threads: int = 0  # torch CPU threads; 0 = leave torch's setting
    # True: recurrent layers as one native call each on the CPU (psg.models.fused_rnn) and the fused Adam
    # update (psg.models.optim); the same function, faster. False: torch's modules and loop (the reference).
    fast_step: bool = True


@dataclass
class InferenceResult:
    model: InferenceModel  # the weights of the best validation epoch
    model_config: InferenceConfig  # sizes and architecture
    history: list[dict[str, float]]  # per epoch: epoch, train_loss, val_loss, lr (at the epoch's end)
    best_epoch: int  # epoch whose weights were kept (1-based)
    config: dict[str, Any]  # the training config, for the run record


def group_slices(target_cols: Mapping[str, Sequence[int]]) -> list[slice]:
    """Each target sub-group's slice of the concatenated target vector, in ``target_cols`` order."""
    out, start = [], 0
    for cols in target_cols.values():
        out.append(slice(start, start + len(cols)))
        start += len(cols)
    return out


def _loss(pred: torch.Tensor, truth: torch.Tensor, slices: list[slice]) -> torch.Tensor:
    """Mean over target groups of each group's MSE over its observed (non-NaN) values; a group with
    nothing observed in this batch is left out. NaNs are replaced before the subtraction, so they
    reach neither the loss nor its gradient."""
    seen = ~torch.isnan(truth)
    err = torch.where(seen, pred - torch.nan_to_num(truth), torch.zeros_like(pred)) ** 2
    per_group = []
    for s in slices:
        n = seen[..., s].sum()
        if n > 0:
            per_group.append(err[..., s].sum() / n)
    if not per_group:  # nothing observed at all: a zero that still depends on pred, so backward() works
        return (pred * 0.0).sum()
    return torch.stack(per_group).mean()


def _lr_factor(cfg: InferenceTrainConfig, step: int, total: int, warmup: int) -> float:
    """Learning-rate multiplier at optimiser step ``step`` (0-based) of ``total``, before any plateau cut."""
    if warmup and step < warmup:
        return (step + 1) / warmup
    if cfg.schedule == "cosine":
        progress = min(1.0, (step - warmup) / max(1, total - warmup))
        return cfg.min_lr_ratio + (1.0 - cfg.min_lr_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress))
    return 1.0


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
    val: np.ndarray | None = None,
) -> InferenceResult:
    """Fit an :class:`InferenceModel` to ``windows`` (N, T, F); early stopping on ``val`` (M, T, F) when given,
    else on a ``val_fraction`` split of ``windows``. See the module docstring."""
    cfg = cfg or InferenceTrainConfig()
    if cfg.schedule not in SCHEDULES:
        raise ValueError(f"schedule must be one of {SCHEDULES}, got {cfg.schedule!r}")
    w = np.asarray(windows, dtype=np.float32)
    if w.ndim != 3 or len(w) < 2:
        raise ValueError(f"need at least 2 training windows (N, T, F), got shape {w.shape}")
    flat_targets = [c for cols in target_cols.values() for c in cols]
    for name, arr in (("training", w), ("validation", val)):
        if arr is None:
            continue
        arr = np.asarray(arr)
        if arr.ndim != 3 or arr.shape[1:] != w.shape[1:] or not len(arr):
            raise ValueError(f"{name} windows must be (n >= 1, {w.shape[1]}, {w.shape[2]}), got {arr.shape}")
        if not np.isfinite(arr[:, :, list(input_cols)]).all():
            raise ValueError(
                f"{name} windows hold NaN or inf in an input; drop those windows first "
                "(a missing target is fine: it is masked)"
            )
        if np.isinf(arr[:, :, flat_targets]).any():
            raise ValueError(f"{name} windows hold inf in a target (NaN marks a missing one)")
    for name, cols in target_cols.items():
        if np.isnan(w[:, :, list(cols)]).all():
            raise ValueError(f"target group {name!r} has no observed value in the training windows")
    groups = {"inputs": list(input_cols), "targets": {k: list(v) for k, v in target_cols.items()}}
    mcfg = InferenceConfig.from_groups(groups, cfg.preset, **cfg.model_args)
    with torch_threads(cfg.threads):
        return _fit(
            w,
            None if val is None else np.asarray(val, dtype=np.float32),
            input_cols,
            target_cols,
            flat_targets,
            mcfg,
            cfg,
        )


def _fit(
    w: np.ndarray,
    val: np.ndarray | None,
    input_cols: Sequence[int],
    target_cols: Mapping[str, Sequence[int]],
    flat_targets: list[int],
    mcfg: InferenceConfig,
    cfg: InferenceTrainConfig,
) -> InferenceResult:
    if val is None:
        rng = np.random.default_rng(cfg.seed)
        order = rng.permutation(len(w))
        n_val = min(max(1, int(round(cfg.val_fraction * len(w)))), len(w) - 1)
        val, train_idx = w[order[:n_val]], np.sort(order[n_val:])
    else:
        train_idx = np.arange(len(w))
    x = torch.from_numpy(w[:, :, list(input_cols)])  # (N, T, I)
    y = torch.from_numpy(w[:, :, flat_targets])  # (N, T, O), NaN = not observed
    dev = torch.device(cfg.device)
    x_val = torch.from_numpy(val[:, :, list(input_cols)]).to(dev)
    y_val = torch.from_numpy(val[:, :, flat_targets]).to(dev)
    slices = group_slices(target_cols)

    model, opt = make_model(mcfg, cfg)
    gen = torch.Generator().manual_seed(cfg.seed)
    per_epoch = cfg.batches_per_epoch or math.ceil(len(train_idx) / cfg.batch_size)
    total_steps = cfg.max_epochs * per_epoch
    warmup = int(round(cfg.warmup_epochs * per_epoch))
    plateau_scale, since_cut = 1.0, 0

    best_val, best_state, best_epoch, stale = math.inf, copy.deepcopy(model.state_dict()), 0, 0
    history: list[dict[str, float]] = []
    step = 0
    for epoch in range(1, cfg.max_epochs + 1):
        model.train()
        batches = _epoch_batches(train_idx, cfg.batch_size, cfg.batches_per_epoch, gen)
        total = 0.0
        for idx in batches:
            lr = cfg.lr * plateau_scale * _lr_factor(cfg, step, total_steps, warmup)
            for group in opt.param_groups:
                group["lr"] = lr
            xb, yb = x[idx].to(dev), y[idx].to(dev)  # (B, T, I), (B, T, O)
            total += train_step(model, opt, xb, yb, slices, cfg.grad_clip) * len(idx)
            step += 1
        model.eval()
        with torch.no_grad():
            val_loss = _loss(model(x_val), y_val, slices).item()
        history.append(
            {"epoch": epoch, "train_loss": total / sum(len(b) for b in batches), "val_loss": val_loss, "lr": lr}
        )
        if val_loss < best_val:
            best_val, best_state, best_epoch, stale, since_cut = (
                val_loss,
                copy.deepcopy(model.state_dict()),
                epoch,
                0,
                0,
            )
        else:
            stale += 1
            since_cut += 1
            if cfg.schedule == "plateau" and since_cut >= cfg.plateau_patience:
                plateau_scale, since_cut = plateau_scale * cfg.plateau_factor, 0
            if stale >= cfg.patience:
                break
    model.load_state_dict(best_state)
    model.eval()
    return InferenceResult(model, mcfg, history, best_epoch, asdict(cfg))


def make_model(mcfg: InferenceConfig, cfg: InferenceTrainConfig) -> tuple[InferenceModel, torch.optim.Optimizer]:
    """The model with its initial weights from ``cfg.seed`` (the same for every condition), and its optimiser."""
    dev = torch.device(cfg.device)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        model = InferenceModel(mcfg).to(dev)
    use_fused_rnn(model, cfg.fast_step)
    fast = fast_adam_options(dev) if cfg.fast_step else {}  # the reference variant keeps torch's defaults
    return model, torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay, **fast)


def train_step(
    model: InferenceModel,
    opt: torch.optim.Optimizer,
    xb: torch.Tensor,
    yb: torch.Tensor,
    slices: list[slice],
    grad_clip: float,
) -> float:
    """One optimiser step on a mini-batch, inputs (B, T, I) and targets (B, T, O) with NaN where not
    observed; returns the batch's loss."""
    loss = _loss(model(xb), yb, slices)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    if grad_clip > 0:  # one bad batch cannot throw the weights off (the 0.007 -> 0.051 jumps)
        torch.nn.utils.clip_grad_norm_(model.parameters(), grad_clip)
    opt.step()
    return loss.item()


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
