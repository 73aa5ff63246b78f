"""Synthetic windows from psg's generative models (TTGAN, CTTGAN, TimeGAN), trained on
exactly the real windows a condition is allowed to see."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from psg.gan.generate import load_run
from psg.gan.train import train

from .data import Prepared, Windows


def train_generator(p: Prepared, real: Windows, cfg: Any, model: str, seed: int, out: Path,
                    label: str | None = None) -> Path:
    """Train ``model`` ("ttgan", "cttgan" or "timegan") on ``real``; returns the run directory.

    The GANs take no mask, so only the windows of ``real`` with every value observed are used."""
    base = cfg.timegan if model == "timegan" else cfg.gan
    tcfg = replace(base, model=model, seq_len=cfg.window, seed=seed, out=str(out), device=cfg.device,
                   threads=cfg.threads or base.threads, label_key=label)
    return train(tcfg, data=p.window_set(real.complete(), label), progress=False)


def sample_windows(run_dir: Path, n: int, seed: int, label: Any = None) -> np.ndarray:
    """``n`` synthetic windows (n, T, F) in physical units."""
    if n <= 0:
        return np.empty((0,), dtype=np.float64)
    gen = load_run(run_dir)
    return gen.sample_labelled(n, label, seed)[0].astype(np.float64)

