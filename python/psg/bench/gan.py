"""``python -m psg.bench gan [--json] [--models ...] [--presets tiny paper] [--steps K] [--threads N]``.

Training speed of each generative model on this CPU: steps per second of each phase (embedding,
supervised, joint; one joint step = 2 generator + 2 embedder updates + 1 discriminator check) at the
``tiny`` preset and at the model's paper preset (timegan-paper: T 24, batch 128; ttgan-paper: T 50,
batch 256), on random windows of ``--features`` features. It also extrapolates the wall time of a full
run at that preset (3 x iterations steps). Tiny timings are medians of ``--steps`` K steps after one
warm-up step. The paper and ``cpu`` presets are timed over ``--paper-steps`` steps (default 1): at the
paper presets with no warm-up (one TTGAN joint step takes tens of seconds on one CPU thread), at ``cpu``
after one (its first step carries one-time costs, up to several times a step). On CUDA every preset
gets one warm-up step.

Each preset is timed with both step variants, alternating within one run: ``reference`` (each update
its own forward pass, as the protocol is written, with ``torch.nn.GRU`` and torch's attention) and ``fast``
(the fused joint iteration and the graph-free supervised step of ``psg.gan.train.Trainer``, and on the CPU
the GRUs' loop over time and TTGAN's attention in native code, ``psg.models.fused_rnn`` and
``psg.models.fused_attention``; same losses); ``speedup`` is their ratio per phase.
``--presets`` also accepts ``cpu`` (the CPU preset).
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
    """Steps/s of each phase for the reference and the fast step, timed alternately (same noise on both)."""
    rng = np.random.default_rng(0)
    trainers: dict[str, Trainer] = {}
    for variant in ("reference", "fast"):
        cfg = make_config(
            model,
            preset,
            data="memory",
            out="",
            device=device,
            checkpoint_every=0,
            fast_step=variant == "fast",
            fused_gru=variant == "fast",
            fused_attention=variant == "fast",
            holdout=0.0,
            early_stop=False,
        )
        n = max(4 * cfg.batch_size, 64)
        labels = rng.integers(0, 4, n) if model == "cttgan" else None
        data = WindowSet(
            rng.random((n, cfg.seq_len, features), dtype=np.float32),
            [f"f{i}" for i in range(features)],
            labels=labels,
            label_names=["a", "b", "c", "d"] if labels is not None else [],
            source="random",
        )
        trainers[variant] = Trainer(cfg, data)
    cfg, trainer = trainers["fast"].cfg, trainers["fast"]
    out: dict[str, Any] = {
        "preset": preset,
        "seq_len": cfg.seq_len,
        "batch_size": cfg.batch_size,
        "features": features,
        "parameters": sum(p.numel() for p in trainer.model.parameters()),
        "timed_steps": steps,
    }
    # CUDA's first step sets kernels up; a CPU's first step allocates and sets up torch's kernels too,
    # which a paper preset's long steps hide and a small preset's do not
    warm_up = 1 if preset in ("tiny", "cpu") or device.startswith("cuda") else 0
    full_run_s = {"reference": 0.0, "fast": 0.0}
    for i, phase in enumerate(PHASES):
        times: dict[str, list[float]] = {"reference": [], "fast": []}
        for tr in trainers.values():
            tr.enter_phase(i)
        for k in range(steps + warm_up):
            for variant, tr in trainers.items():  # alternate, so load changes hit both alike
                t0 = time.perf_counter()
                tr.step()
                if device.startswith("cuda"):
                    torch.cuda.synchronize()
                if k >= warm_up:
                    times[variant].append(time.perf_counter() - t0)
        for variant, ts in times.items():
            rate = 1.0 / statistics.median(ts)
            out.setdefault(variant, {})[f"{phase}_steps_per_s"] = rate
            full_run_s[variant] += cfg.iterations / rate
        out.setdefault("speedup", {})[phase] = (
            out["fast"][f"{phase}_steps_per_s"] / out["reference"][f"{phase}_steps_per_s"]
        )
    for variant, secs in full_run_s.items():
        out[variant]["full_run_estimate_h"] = secs / 3600
    out.update({f"{ph}_steps_per_s": out["fast"][f"{ph}_steps_per_s"] for ph in PHASES})  # the default variant
    out["full_run_estimate_h"] = out["fast"]["full_run_estimate_h"]
    out["iterations_per_phase"] = cfg.iterations
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m psg.bench gan", description=__doc__.split("\n\n")[0])
    p.add_argument("--models", nargs="+", default=list(MODELS), choices=MODELS)
    p.add_argument("--presets", nargs="+", default=["tiny", "paper"], choices=("tiny", "paper", "cpu"))
    p.add_argument("--steps", type=int, default=5, help="timed steps per phase at tiny (after one warm-up)")
    p.add_argument("--paper-steps", type=int, default=1, help="timed steps per phase at the paper and cpu presets")
    p.add_argument("--features", type=int, default=6, help="features per step of the random windows")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1: a shared machine)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", action="store_true", help="print one JSON object keyed by model and preset")
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    res: dict[str, Any] = {}
    for model in a.models:
        for preset in a.presets:
            name = DEFAULT_PRESET[model] if preset == "paper" else preset
            steps = a.steps if preset == "tiny" else a.paper_steps
            r = measure(model, name, steps, a.features, a.device)
            res.setdefault(model, {})[preset] = {
                **r,
                "threads": a.threads,
                "device": a.device,
                "torch": torch.__version__,
            }
    if a.json:
        print(json.dumps(res))
        return 0
    from rich.table import Table

    from psg.util.console import print_table

    t = Table(title=f"GAN training steps/s, {a.device}, {a.threads} thread(s)")
    for col in ("model", "preset", "T x B", "params", "step", "embed", "superv", "joint", "full run"):
        t.add_column(col)
    for model in a.models:
        for preset in a.presets:
            r = res[model][preset]
            for variant in ("reference", "fast"):
                v = r[variant]
                t.add_row(
                    model,
                    r["preset"],
                    f"{r['seq_len']} x {r['batch_size']}",
                    f"{r['parameters']:,}",
                    variant,
                    *(f"{v[f'{ph}_steps_per_s']:.2f}" for ph in PHASES),
                    f"{v['full_run_estimate_h']:.1f} h",
                )
            t.add_row("", "", "", "", "speedup", *(f"{r['speedup'][ph]:.2f}x" for ph in PHASES), "")
    print_table(t)
    return 0


if __name__ == "__main__":
    sys.exit(main())
