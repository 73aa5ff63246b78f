"""Synthetic windows from psg's generative models (TTGAN, CTTGAN, TimeGAN), trained on
exactly the real windows a condition is allowed to see."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from psg.gan.generate import load_run
from psg.gan.train import make_config, train

from .data import Prepared, Windows


def train_generator(p: Prepared, real: Windows, cfg: Any, model: str, seed: int, out: Path,
                    label: str | None = None) -> Path:
    """Train ``model`` ("ttgan", "cttgan" or "timegan") on ``real``; returns the run directory."""
    preset = cfg.timegan_preset if model == "timegan" else cfg.gan_preset
    overrides = dict(cfg.gan_args)
    tcfg = make_config(model, preset, seq_len=cfg.window, iterations=cfg.gan_iterations, seed=seed, out=str(out),
                       device=cfg.device, threads=cfg.threads or None, label_key=label, **overrides)
    return train(tcfg, data=p.window_set(real, label), progress=False)


def sample_windows(run_dir: Path, n: int, seed: int, label: Any = None) -> np.ndarray:
    """``n`` synthetic windows (n, T, F) in physical units."""
    if n <= 0:
        return np.empty((0,), dtype=np.float64)
    gen = load_run(run_dir)
    return gen.sample_labelled(n, label, seed)[0].astype(np.float64)

