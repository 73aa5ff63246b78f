"""``python -m psg.bench inference [--json] [--presets quick paper] [--steps K] [--threads N]``.

Training speed of the inference model (inputs -> force + markers) on this CPU: optimiser steps per
second at the ``quick`` preset (the CPU experiments': LSTM 32 x 3, batch 32) and the ``paper`` preset
(LSTM 128 x 3, batch 128), on random windows of the gripper's layout (its inputs and target groups,
with 12 % of the marker values missing, as occlusion leaves them).

Each preset is timed with both step variants, alternating step by step within one run, so that a
change in the machine's load hits both alike: ``reference`` (``torch.nn.LSTM`` and torch's default
AdamW loop) and ``fast`` (``InferenceTrainConfig.fast_step``: the LSTM's loop over time in native code,
``psg.models.fused_rnn``, and the fused AdamW update; the same function). Timings are medians of K
steps after two warm-up steps; ``speedup`` is the ratio of the medians.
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

from psg.dataset.features import GRIPPER
from psg.experiment.inference import InferenceTrainConfig, group_slices, make_model, train_step
from psg.models.inference import InferenceConfig

PRESETS = {"quick": dict(batch_size=32, lr=6e-3, grad_clip=0.0), "paper": dict(batch_size=128, lr=3e-3)}
WINDOW = 24  # steps per window (the experiments')
MISSING = 0.12  # share of marker values left NaN


def measure(preset: str, steps: int, device: str) -> dict[str, Any]:
    """Steps/s of the reference and the fast variant, timed alternately on the same batches."""
    names = list(GRIPPER.names)
    groups = GRIPPER.to_json()["groups"]
    targets = {g: [names.index(n) for n in cols] for g, cols in groups["targets"].items()}
    mcfg = InferenceConfig.from_groups(groups, preset)
    cfgs = {
        v: InferenceTrainConfig(preset=preset, fast_step=v == "fast", device=device, **PRESETS[preset])
        for v in ("reference", "fast")
    }
    batch = cfgs["fast"].batch_size
    rng = np.random.default_rng(0)
    x = torch.from_numpy(rng.random((batch, WINDOW, mcfg.n_inputs), dtype=np.float32)).to(device)
    y = rng.random((batch, WINDOW, mcfg.n_outputs), dtype=np.float32)
    slices = group_slices(targets)
    markers = slices[list(targets).index("markers")]
    y[:, :, markers][rng.random(y[:, :, markers].shape) < MISSING] = np.nan
    y_t = torch.from_numpy(y).to(device)
    runs = {v: make_model(mcfg, cfg) for v, cfg in cfgs.items()}
    times: dict[str, list[float]] = {v: [] for v in runs}
    for k in range(steps + 2):
        for v, (model, opt) in runs.items():  # alternate, so load changes hit both alike
            t0 = time.perf_counter()
            train_step(model, opt, x, y_t, slices, cfgs[v].grad_clip)
            if device.startswith("cuda"):
                torch.cuda.synchronize()
            if k >= 2:
                times[v].append(time.perf_counter() - t0)
    out: dict[str, Any] = {
        "preset": preset,
        "cell": mcfg.cell,
        "hidden": mcfg.hidden,
        "num_layers": mcfg.num_layers,
        "seq_len": WINDOW,
        "batch_size": batch,
        "inputs": mcfg.n_inputs,
        "outputs": mcfg.n_outputs,
        "parameters": sum(p.numel() for p in runs["fast"][0].parameters()),
        "timed_steps": steps,
    }
    for v, ts in times.items():
        out[v] = {"steps_per_s": 1.0 / statistics.median(ts), "median_ms": 1e3 * statistics.median(ts)}
    out["speedup"] = out["fast"]["steps_per_s"] / out["reference"]["steps_per_s"]
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m psg.bench inference", description=__doc__.split("\n\n")[0])
    p.add_argument("--presets", nargs="+", default=["quick", "paper"], choices=sorted(PRESETS))
    p.add_argument("--steps", type=int, default=40, help="timed steps per variant (after two warm-up steps)")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1: a shared machine)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", action="store_true", help="print one JSON object keyed by preset")
    a = p.parse_args(argv)
    if a.steps < 1:
        p.error("--steps must be >= 1")
    torch.set_num_threads(a.threads)
    res = {
        preset: {
            **measure(preset, a.steps, a.device),
            "threads": a.threads,
            "device": a.device,
            "torch": torch.__version__,
        }
        for preset in a.presets
    }
    if a.json:
        print(json.dumps(res))
        return 0
    from rich.table import Table

    from psg.util.console import print_table

    t = Table(title=f"Inference-model training steps/s, {a.device}, {a.threads} thread(s)")
    for col in ("preset", "model", "T x B", "params", "reference", "fast", "speedup"):
        t.add_column(col)
    for preset, r in res.items():
        t.add_row(
            preset,
            f"{r['cell'].upper()} {r['hidden']} x {r['num_layers']}",
            f"{r['seq_len']} x {r['batch_size']}",
            f"{r['parameters']:,}",
            f"{r['reference']['steps_per_s']:.1f}",
            f"{r['fast']['steps_per_s']:.1f}",
            f"{r['speedup']:.2f}x",
        )
    print_table(t)
    return 0


if __name__ == "__main__":
    sys.exit(main())
