"""Synthetic windows from psg's generative models (TTGAN, CTTGAN, TimeGAN), trained on
exactly the real windows a condition is allowed to see."""
from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from psg.gan.generate import load_run
from psg.gan import checkpoint
from psg.gan.train import config_from_checkpoint, make_config, resume, train

from .data import ExperimentError, Prepared, Windows


def train_generator(p: Prepared, real: Windows, cfg: Any, model: str, seed: int, out: Path,
                    label: str | None = None) -> Path:
    """Train ``model`` ("ttgan", "cttgan" or "timegan") on ``real``; returns the run directory."""
    preset = cfg.timegan_preset if model == "timegan" else cfg.gan_preset
    overrides = dict(cfg.gan_args)
    tcfg = make_config(model, preset, seq_len=cfg.window, iterations=cfg.gan_iterations, seed=seed, out=str(out),
                       device=cfg.device, threads=cfg.threads or None, label_key=label, **overrides)
    if (out / "checkpoints" / checkpoint.LAST).exists():  # an interrupted experiment's run: continue it
        saved = asdict(config_from_checkpoint(checkpoint.load(out)))
        if {k: v for k, v in saved.items() if k not in ("out", "device")} != \
                {k: v for k, v in asdict(tcfg).items() if k not in ("out", "device")}:
            raise ExperimentError(f"{out} holds a GAN run of another configuration; remove it or choose another --out")
        return resume(out, data=p.window_set(real, label), progress=False)
    return train(tcfg, data=p.window_set(real, label), progress=False)


def sample_windows(run_dir: Path, n: int, seed: int, label: Any = None) -> np.ndarray:
    """``n`` synthetic windows (n, T, F) in physical units."""
    if n <= 0:
        return np.empty((0,), dtype=np.float64)
    gen = load_run(run_dir)
    return gen.sample_labelled(n, label, seed)[0].astype(np.float64)

