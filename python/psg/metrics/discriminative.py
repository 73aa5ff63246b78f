"""Discriminative score, TimeGAN protocol (jsyoon0823/TimeGAN metrics/discriminative_metrics.py).

A post-hoc 1-layer GRU (hidden floor(F/2)) reads a whole window and says real or synthetic from its final
state. Real and synthetic are each split 80/20; it trains 2000 iterations on 128 real + 128 synthetic
windows with BCE; the score is |test accuracy - 0.5| (0 = indistinguishable, 0.5 = fully told apart).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from psg.metrics._common import GRUHead, as_windows, one_thread, random_batch


def discriminative_score(
    real: np.ndarray,
    synthetic: np.ndarray,
    *,
    iterations: int = 2000,
    batch_size: int = 128,
    train_rate: float = 0.8,
    seed: int = 0,
) -> float:
    """One run of the TimeGAN discriminative score on (n, T, F) windows scaled to [0, 1]."""
    with one_thread(seed):
        return _discriminative(real, synthetic, iterations, batch_size, train_rate, seed)


def _discriminative(
    real: np.ndarray, synthetic: np.ndarray, iterations: int, batch_size: int, train_rate: float, seed: int
) -> float:
    xr, xs = as_windows(real, "real"), as_windows(synthetic, "synthetic")
    if xr.shape[1:] != xs.shape[1:]:
        raise ValueError(f"real windows are {tuple(xr.shape[1:])}, synthetic {tuple(xs.shape[1:])}")
    gen = torch.Generator().manual_seed(seed)
    model = GRUHead(xr.shape[2], max(1, xr.shape[2] // 2), 1, sequence=False)
    opt = torch.optim.Adam(model.parameters())  # TF defaults: lr 1e-3, betas (0.9, 0.999)

    def split(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:  # separate 80/20 split of each set
        idx = torch.randperm(len(x), generator=gen)
        cut = int(len(x) * train_rate)
        return x[idx[:cut]], x[idx[cut:]]

    (r_train, r_test), (s_train, s_test) = split(xr), split(xs)
    if min(len(r_train), len(s_train), len(r_test), len(s_test)) == 0:
        raise ValueError("too few windows for an 80/20 split of each set")
    for _ in range(iterations):
        logit_r = model(random_batch(r_train, batch_size, gen))  # (B, 1)
        logit_s = model(random_batch(s_train, batch_size, gen))  # (B, 1)
        loss = F.binary_cross_entropy_with_logits(
            logit_r, torch.ones_like(logit_r)
        ) + F.binary_cross_entropy_with_logits(logit_s, torch.zeros_like(logit_s))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    with torch.no_grad():
        correct = (model(r_test) > 0).sum() + (model(s_test) <= 0).sum()  # logit > 0 <=> p > 0.5
    accuracy = correct.item() / (len(r_test) + len(s_test))
    return abs(accuracy - 0.5)
