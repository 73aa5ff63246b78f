"""Helpers shared by the generative-model tests."""

from __future__ import annotations

import numpy as np

from psg.gan.data import WindowSet


def labelled_levels(n: int = 200, seq_len: int = 6, seed: int = 0) -> WindowSet:
    """Two behaviours: 'low' sits near 1.0, 'high' near 3.0; a second feature ramps in both."""
    rng = np.random.default_rng(seed)
    lab = rng.integers(0, 2, n)
    level = np.where(lab == 0, 1.0, 3.0)[:, None] + 0.1 * rng.standard_normal((n, seq_len))
    ramp = np.arange(seq_len) / seq_len + 0.05 * rng.standard_normal((n, seq_len))
    return WindowSet(
        np.stack([level, ramp], axis=2).astype(np.float32),
        ["level", "ramp"],
        units=["V", "s"],
        labels=lab,
        label_names=["low", "high"],
        label_key="behaviour",
        fps=10.0,
        source="memory",
    )
