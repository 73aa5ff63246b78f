"""Predictive scores: train on synthetic, test on real (TSTR), mean absolute error.

* :func:`predictive_score_timegan`, TimeGAN protocol (metrics/predictive_metrics.py): a 1-layer GRU
  (hidden floor(F/2)) -> Linear(1) -> sigmoid on every step predicts the *last* feature one step ahead
  from the other features (inputs: features 0..F-2 at steps 0..T-2; target: feature F-1 at steps 1..T-1);
  5000 iterations, batch 128, MAE loss, Adam; MAE on all real windows.
* :func:`predictive_score_ttgan`, the TTGAN authors' protocol (metrics/predictive_gpu.py): GRU(12) ->
  Linear(F) reads the first T-1 steps of all features and predicts all features at the last step;
  100 epochs, batch 128, Adam, MAE; evaluated on real[:len(synthetic)].
"""

from __future__ import annotations

import numpy as np
import torch

from psg.metrics._common import GRUHead, as_windows, one_thread, random_batch


def _check(real: np.ndarray, synthetic: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    xr, xs = as_windows(real, "real"), as_windows(synthetic, "synthetic")
    if xr.shape[1:] != xs.shape[1:]:
        raise ValueError(f"real windows are {tuple(xr.shape[1:])}, synthetic {tuple(xs.shape[1:])}")
    if xr.shape[1] < 2:
        raise ValueError("the predictive score needs windows of at least 2 steps")
    return xr, xs


def predictive_score_timegan(
    real: np.ndarray, synthetic: np.ndarray, *, iterations: int = 5000, batch_size: int = 128, seed: int = 0
) -> float:
    """One run of TimeGAN's predictive score on (n, T, F) windows scaled to [0, 1]; needs F >= 2."""
    with one_thread(seed):
        return _predictive_timegan(real, synthetic, iterations, batch_size, seed)


def _predictive_timegan(real: np.ndarray, synthetic: np.ndarray, iterations: int, batch_size: int, seed: int) -> float:
    xr, xs = _check(real, synthetic)
    n_feat = xr.shape[2]
    if n_feat < 2:
        raise ValueError("TimeGAN's predictive score predicts the last feature from the others: needs F >= 2")
    gen = torch.Generator().manual_seed(seed)
    model = GRUHead(n_feat - 1, max(1, n_feat // 2), 1, sequence=True)
    opt = torch.optim.Adam(model.parameters())
    for _ in range(iterations):
        b = random_batch(xs, batch_size, gen)  # (B, T, F)
        pred = torch.sigmoid(model(b[:, :-1, :-1]))  # (B, T-1, 1)
        loss = (pred - b[:, 1:, -1:]).abs().mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    with torch.no_grad():
        pred = torch.sigmoid(model(xr[:, :-1, :-1]))  # (n, T-1, 1)
        return (pred - xr[:, 1:, -1:]).abs().mean().item()  # equal lengths: mean of per-window MAEs


def predictive_score_ttgan(
    real: np.ndarray,
    synthetic: np.ndarray,
    *,
    epochs: int = 100,
    batch_size: int = 128,
    hidden: int = 12,
    seed: int = 0,
) -> float:
    """One run of the TTGAN authors' predictive score (all features at the last step)."""
    with one_thread(seed):
        return _predictive_ttgan(real, synthetic, epochs, batch_size, hidden, seed)


def _predictive_ttgan(
    real: np.ndarray, synthetic: np.ndarray, epochs: int, batch_size: int, hidden: int, seed: int
) -> float:
    xr, xs = _check(real, synthetic)
    gen = torch.Generator().manual_seed(seed)
    model = GRUHead(xr.shape[2], hidden, xr.shape[2], sequence=False)
    opt = torch.optim.Adam(model.parameters())  # Keras defaults (lr 1e-3)
    for _ in range(epochs):
        order = torch.randperm(len(xs), generator=gen)  # Keras fit shuffles every epoch
        for start in range(0, len(xs), batch_size):
            b = xs[order[start : start + batch_size]]  # (B, T, F)
            loss = (model(b[:, :-1]) - b[:, -1]).abs().mean()  # (B, F) vs (B, F)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
    test = xr[: len(xs)]
    with torch.no_grad():
        return (model(test[:, :-1]) - test[:, -1]).abs().mean().item()
