"""Synthetic windows from psg's generative models (TTGAN, CTTGAN, TimeGAN), trained on
exactly the real windows a condition is allowed to see."""

from __future__ import annotations

from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from psg.gan import checkpoint
from psg.gan.data import trainable_with_gaps
from psg.gan.generate import load_run
from psg.gan.train import TrainConfig, config_from_checkpoint, resume, train

from .data import ExperimentError, Prepared, Windows


def generator_config(
    cfg: Any, model: str, seed: int = 0, out: Path = Path("."), label: str | None = None
) -> TrainConfig:
    """The TrainConfig an experiment gives ``model``: its nested GAN config, with the experiment's window,
    seed, device and threads."""
    base = cfg.timegan if model == "timegan" else cfg.gan
    return replace(
        base,
        model=model,
        seq_len=cfg.window,
        seed=seed,
        out=str(out),
        device=cfg.device,
        threads=cfg.threads or base.threads,
        label_key=label,
    )


def describe_generator(cfg: Any, model: str) -> str:
    """What actually trains, in one phrase: preset, iterations, batch, window and the network's widths."""
    from psg.models import model_config

    t = generator_config(cfg, model)
    classes = {"n_labels": 2} if model == "cttgan" else {}  # the widths do not depend on the class count
    m = asdict(model_config(model, **{**t.model_args, **classes}))
    widths = ("hidden", "num_layers", "cell") + (("d_model", "n_blocks", "n_heads", "d_ff") if "d_model" in m else ())
    steps = (
        f"at most {t.iterations} iterations per phase within a {t.budget_minutes:g}-minute budget"
        if t.budget_minutes
        else f"{t.iterations} iterations per phase"
    )
    loss = f"; the sliced distance, weight {m['sliced']:g}" if m.get("sliced") else ""  # not the protocol's loss
    return (
        f"{model.upper()} from preset `{t.preset}`: {steps}, batch {t.batch_size}, "
        f"windows of {t.seq_len}, lr {t.lr:g}; " + ", ".join(f"{k} {m[k]}" for k in widths) + loss
    )


def train_generator(
    p: Prepared, real: Windows, cfg: Any, model: str, seed: int, out: Path, label: str | None = None
) -> Path:
    """Train ``model`` ("ttgan", "cttgan" or "timegan") on ``real``; returns the run directory.

    Windows with gaps (an occluded marker) are kept where a masked loss can learn from them
    (:func:`psg.gan.data.trainable_with_gaps`); the missing values add nothing to the GANs' losses."""
    tcfg = generator_config(cfg, model, seed, out, label)
    data = p.window_set(real.take(trainable_with_gaps(real.x)), label)
    if (out / "checkpoints" / checkpoint.LAST).exists():  # an interrupted experiment's run: continue it
        saved = asdict(config_from_checkpoint(checkpoint.load(out)))
        if {k: v for k, v in saved.items() if k not in ("out", "device")} != {
            k: v for k, v in asdict(tcfg).items() if k not in ("out", "device")
        }:
            raise ExperimentError(f"{out} holds a GAN run of another configuration; remove it or choose another --out")
        return resume(out, data=data, progress=False)
    return train(tcfg, data=data, progress=False)


def sample_windows(run_dir: Path, n: int, seed: int, label: Any = None) -> np.ndarray:
    """``n`` synthetic windows (n, T, F) in physical units."""
    if n <= 0:
        return np.empty((0,), dtype=np.float64)
    gen = load_run(run_dir)
    return gen.sample_labelled(n, label, seed)[0].astype(np.float64)
