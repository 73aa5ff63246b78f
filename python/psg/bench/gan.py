"""``python -m psg.bench gan [--json] [--models ...] [--presets tiny paper] [--steps K] [--threads N]``.

Training speed of each generative model on this CPU: steps per second of each phase (embedding,
supervised, joint; one joint step = 2 generator + 2 embedder updates + 1 discriminator check) at the
``tiny`` preset and at the model's paper preset (timegan-paper: T 24, batch 128; ttgan-paper: T 50,
batch 256), on random windows of ``--features`` features. It also extrapolates the wall time of a full
run at that preset (3 x iterations steps). Tiny timings are medians of K steps after one warm-up step;
paper timings are single steps (``--paper-steps``, default 1, no warm-up: one TTGAN joint step takes
tens of seconds on one CPU thread). On CUDA every preset gets one warm-up step.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from typing import Any

import numpy as np
import torch

from psg.gan.data import WindowSet
from psg.gan.train import DEFAULT_PRESET, PHASES, Trainer, make_config

MODELS = ("timegan", "ttgan", "cttgan")


def measure(model: str, preset: str, steps: int, features: int, device: str) -> dict[str, Any]:
    cfg = make_config(model, preset, data="memory", out="", device=device, checkpoint_every=0)
    rng = np.random.default_rng(0)
    n = max(4 * cfg.batch_size, 64)
    labels = rng.integers(0, 4, n) if model == "cttgan" else None
    data = WindowSet(rng.random((n, cfg.seq_len, features), dtype=np.float32), [f"f{i}" for i in range(features)],
                     labels=labels, label_names=["a", "b", "c", "d"] if labels is not None else [], source="random")
    trainer = Trainer(cfg, data)
    out: dict[str, Any] = {"preset": preset, "seq_len": cfg.seq_len, "batch_size": cfg.batch_size,
                           "features": features, "parameters": sum(p.numel() for p in trainer.model.parameters()),
                           "timed_steps": steps}
    full_run_s = 0.0
    for i, phase in enumerate(PHASES):
        trainer.steps_done = i * cfg.iterations
        times = []
        warm_up = 1 if preset == "tiny" or device.startswith("cuda") else 0  # CUDA's first step sets kernels up
        for k in range(steps + warm_up):
            t0 = time.perf_counter()
            trainer.step()
            if device.startswith("cuda"):
                torch.cuda.synchronize()
            if k >= warm_up:
                times.append(time.perf_counter() - t0)
        rate = 1.0 / statistics.median(times)
        out[f"{phase}_steps_per_s"] = rate
        full_run_s += cfg.iterations / rate
    out["full_run_estimate_h"] = full_run_s / 3600
    out["iterations_per_phase"] = cfg.iterations
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m psg.bench gan", description=__doc__.split("\n\n")[0])
    p.add_argument("--models", nargs="+", default=list(MODELS), choices=MODELS)
    p.add_argument("--presets", nargs="+", default=["tiny", "paper"], choices=("tiny", "paper"))
    p.add_argument("--steps", type=int, default=5, help="timed steps per phase at tiny (after one warm-up)")
    p.add_argument("--paper-steps", type=int, default=1, help="timed steps per phase at the paper presets")
    p.add_argument("--features", type=int, default=6, help="features per step of the random windows")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1: a shared machine)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", action="store_true", help="print one JSON object keyed by model and preset")
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    res: dict[str, Any] = {}
    for model in a.models:
        for preset in a.presets:
            name = DEFAULT_PRESET[model] if preset == "paper" else "tiny"
            steps = a.steps if preset == "tiny" else a.paper_steps
            r = measure(model, name, steps, a.features, a.device)
            res.setdefault(model, {})[preset] = {**r, "threads": a.threads, "device": a.device, "torch": torch.__version__}
    if a.json:
        print(json.dumps(res))
        return 0
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"GAN training steps/s, {a.device}, {a.threads} thread(s)")
    for col in ("model", "preset", "T x B", "params", "embed", "superv", "joint", "full run"):
        t.add_column(col)
    for model in a.models:
        for preset in a.presets:
            r = res[model][preset]
            t.add_row(model, r["preset"], f"{r['seq_len']} x {r['batch_size']}", f"{r['parameters']:,}",
                      *(f"{r[f'{ph}_steps_per_s']:.2f}" for ph in PHASES), f"{r['full_run_estimate_h']:.1f} h")
    Console().print(t)
    return 0


if __name__ == "__main__":
    sys.exit(main())
