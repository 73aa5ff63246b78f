"""Helpers shared by the post-hoc metric networks."""

from __future__ import annotations

import contextlib
from typing import Iterator

import numpy as np
import torch

from psg.models.fused_rnn import FusedRecurrent, per_step
from psg.models.threads import torch_threads


@contextlib.contextmanager
def one_thread(seed: int) -> Iterator[None]:
    """Run a post-hoc metric net on one CPU thread with its own seed, leaving the caller's state alone.

    These nets are tiny (a GRU of floor(F/2) units); extra threads only add contention, and on a shared
    machine they slowed the discriminative score down twenty-fold.
    """
    with torch_threads(1), torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        yield


def as_windows(x: np.ndarray, name: str) -> torch.Tensor:
    """Check an (n, T, F) array of finite values and return it as a float32 tensor."""
    arr = np.asarray(x, dtype=np.float32)
    if arr.ndim != 3 or min(arr.shape) < 1:
        raise ValueError(f"{name} must be windows (n, T, F), got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} contains NaN or inf")
    return torch.from_numpy(arr)


def random_batch(x: torch.Tensor, batch_size: int, gen: torch.Generator) -> torch.Tensor:
    """TimeGAN's batch_generator: the first batch_size windows of a fresh permutation."""
    return x[torch.randperm(len(x), generator=gen)[:batch_size]]


class GRUHead(FusedRecurrent):
    """1-layer GRU followed by a linear layer, on every step (``sequence=True``) or on the last one."""

    def __init__(self, in_dim: int, hidden: int, out_dim: int, sequence: bool):
        super().__init__()
        self.rnn = torch.nn.GRU(in_dim, hidden, batch_first=True)
        self.head = torch.nn.Linear(hidden, out_dim)
        self.sequence = sequence

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.run_rnn(x)  # (B, T, hidden), fused on the CPU (psg.models.fused_rnn)
        return per_step(self.head, out) if self.sequence else self.head(out[:, -1])  # (B, T, out) or (B, out)
