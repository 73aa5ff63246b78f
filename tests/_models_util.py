"""Helpers shared by the generative-model tests."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import torch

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


def assert_same_training(
    ref: tuple[list[dict[str, Any]], dict], fast: tuple[list[dict[str, Any]], dict], weight_atol: float = 3e-4
) -> None:
    """Two runs of the same steps, each (losses of every step, final state_dict), trained alike: the
    losses to 1e-4 and the weights to a fraction of an Adam step. Adam normalises each gradient, so
    rounding differences in near-zero gradients (a bias) can move a weight by a fraction of one step
    (lr 1e-3; CI saw 1.2e-4 after 12 steps); a real difference would be whole steps."""
    (ref_losses, ref_w), (fast_losses, fast_w) = ref, fast
    for a, b in zip(ref_losses, fast_losses, strict=True):
        for k in a:
            assert float(b[k]) == pytest.approx(float(a[k]), rel=1e-4, abs=1e-6), k
    for k in ref_w:
        torch.testing.assert_close(fast_w[k], ref_w[k], rtol=1e-4, atol=weight_atol)


def train_reference_and_fast(model: str, model_args: dict[str, Any], steps: int = 12) -> dict[bool, tuple[list, dict]]:
    """{fast_step: (losses of every step, final state_dict)} of the tiny preset on 8-step Sines windows with
    ``model_args``: 4 embedding, 4 supervised and 4 joint steps for the default 12."""
    from psg.gan import train as T
    from psg.gan.data import load_windows

    data = load_windows("sines", 8)
    runs = {}
    for fast in (False, True):
        cfg = T.make_config(
            model, "tiny", data="memory", out="", seq_len=8, iterations=4, fast_step=fast, model_args=model_args
        )
        tr = T.Trainer(cfg, data)
        losses = [tr.step()[2] for _ in range(steps)]
        runs[fast] = losses, tr.model.state_dict()
    return runs
