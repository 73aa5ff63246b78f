"""Training checkpoints that load without unpickling arbitrary objects.

A checkpoint is one ``torch.save`` file holding only tensors and plain Python values:

    format          "psg-gan-checkpoint/1"
    version         psg package version that wrote it
    step            optimiser steps done so far (the global step counter of the run)
    config          the resolved run config (dict; model config under "model")
    model           state_dict of the model
    ema             {state_dict key: averaged weight} of the sampling nets ({} without ``ema_decay``); samples use it
    optimizers      {name: optimizer state_dict}
    rng             {"torch": ByteTensor, "batch": ByteTensor, "numpy": dict, "python": tuple}
    scaler          MinMaxScaler.state_dict()
    data            feature names, units, label names, fps, ... of the training data
    train_state     the loop's own state: phase starts, early-stop counters, best quality, timings

Loading always uses ``torch.load(weights_only=True)``; a file that needs any other class to unpickle is
refused with :class:`CheckpointError` and nothing in it is executed.
"""

from __future__ import annotations

import os
import pickle
import random
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

import psg
from psg import PsgError

FORMAT = "psg-gan-checkpoint/1"
LAST = "last.pt"
BEST = "best.pt"  # the checkpoint with the best quality score (psg.gan.train)
LATE = "late_"  # late_XXXXXXXX.pt: the mix_late checkpoints of the joint phase's end, sampled with best.pt


def late_name(step: int) -> str:
    return f"{LATE}{step:08d}.pt"


def late_files(run_dir: Path) -> list[Path]:
    """A run's mix_late checkpoints, oldest first (none when it was trained without ``mix_late``)."""
    return sorted((Path(run_dir) / "checkpoints").glob(f"{LATE}*.pt"))


class CheckpointError(PsgError, RuntimeError):
    """A checkpoint is missing, unsafe to load, or not one of ours."""


def rng_state(batch_generator: torch.Generator) -> dict[str, Any]:
    """Every random state a run depends on, as weights_only-safe values."""
    np_state = np.random.get_state(legacy=False)
    version, state, gauss = random.getstate()
    return {
        "torch": torch.get_rng_state(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
        "batch": batch_generator.get_state(),
        "numpy": {
            "bit_generator": np_state["bit_generator"],
            "key": torch.from_numpy(np_state["state"]["key"].astype(np.int64)),
            "pos": int(np_state["state"]["pos"]),
            "has_gauss": int(np_state["has_gauss"]),
            "gauss": float(np_state["gauss"]),
        },
        "python": [version, list(state), gauss],
    }


def set_rng_state(state: dict[str, Any], batch_generator: torch.Generator) -> None:
    torch.set_rng_state(state["torch"])
    if state["cuda"] and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
    batch_generator.set_state(state["batch"])
    n = state["numpy"]
    np.random.set_state(
        {
            "bit_generator": n["bit_generator"],
            "has_gauss": n["has_gauss"],
            "gauss": n["gauss"],
            "state": {"key": n["key"].numpy().astype(np.uint32), "pos": n["pos"]},
        }
    )
    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))


def save(
    path: Path,
    *,
    step: int,
    config: dict[str, Any],
    model: torch.nn.Module | dict[str, Any],
    optimizers: dict[str, torch.optim.Optimizer | dict[str, Any]],
    scaler: dict[str, Any],
    data: dict[str, Any],
    batch_generator: torch.Generator | None = None,
    rng: dict[str, Any] | None = None,
    train_state: dict[str, Any] | None = None,
    ema: dict[str, torch.Tensor] | None = None,
) -> Path:
    """Write a checkpoint atomically (temporary file, then rename) and return its path.

    ``model`` and ``optimizers`` may be modules or already-taken state dicts, and ``rng`` an already-taken
    :func:`rng_state`, so that a copy frozen in the training thread can be written from another thread.
    """
    if rng is None:
        if batch_generator is None:
            raise ValueError("give batch_generator or rng")
        rng = rng_state(batch_generator)
    payload = {
        "format": FORMAT,
        "version": psg.__version__,
        "step": int(step),
        "config": config,
        "model": model if isinstance(model, dict) else model.state_dict(),
        "ema": ema or {},
        "optimizers": {k: o if isinstance(o, dict) else o.state_dict() for k, o in optimizers.items()},
        "rng": rng,
        "scaler": scaler,
        "data": data,
        "train_state": train_state or {},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)
    return path


def resolve(path: Path) -> Path:
    """A checkpoint file, or a run directory (its ``checkpoints/last.pt``)."""
    path = Path(path)
    if path.is_dir():
        path = path / "checkpoints" / LAST
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
    return path


def load(path: Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Load a checkpoint with ``weights_only=True``; refuse anything that needs arbitrary unpickling."""
    path = resolve(path)
    if not zipfile.is_zipfile(path):  # torch.save writes a zip archive; anything else is not ours
        raise CheckpointError(
            f"{path} is not a psg GAN checkpoint (not a torch.save file); give a run directory "
            f"or one of its checkpoints/step_*.pt files"
        )
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as exc:
        raise CheckpointError(
            f"refusing to load {path}: it needs arbitrary Python objects to unpickle, which could run code. "
            f"psg checkpoints hold only tensors and plain values. (torch said: {str(exc).splitlines()[0]})"
        ) from None
    except (RuntimeError, EOFError, OSError) as exc:
        raise CheckpointError(f"cannot read checkpoint {path}: {exc}") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a psg GAN checkpoint (format {FORMAT!r} expected)")
    return payload
