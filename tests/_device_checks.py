"""The device checks behind the CUDA-marked tests, as plain functions (no pytest needed).

``tests/test_cuda.py`` runs them under pytest (``-m cuda`` on a GPU; the CPU variants run everywhere);
``scripts/gpu-check.sh`` calls them directly on a GPU box where pytest is not installed. Each takes a
scratch directory and a device, raises ``AssertionError`` on failure, and returns a short note.

Two checks need a fresh interpreter; this file is also their child process:

    python tests/_device_checks.py exact-resume DIR DEVICE
    python -m torch.distributed.run --standalone --nproc-per-node 1 tests/_device_checks.py torchrun-train DIR DEVICE
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Iterator

import numpy as np
import torch

HERE = Path(__file__).resolve()
sys.path.insert(0, str(HERE.parent))  # _models_util, when run as a script

from _models_util import labelled_levels  # noqa: E402
from psg.gan import checkpoint, cli  # noqa: E402
from psg.gan import train as T  # noqa: E402
from psg.gan.generate import load_run  # noqa: E402
from psg.gan.generate import main as generate_main  # noqa: E402

CHILD_TIMEOUT_S = 300


def _tensors_of(payload: dict) -> list[torch.Tensor]:
    """Every tensor of a checkpoint's model and optimiser states."""
    found = list(payload["model"].values())
    for opt in payload["optimizers"].values():
        found += [v for state in opt["state"].values() for v in state.values() if isinstance(v, torch.Tensor)]
    return found


def check_device_placement(tmp: Path, device: str) -> str:
    """Data, labels, weights and optimiser moments live on the device; a run there samples there."""
    want = torch.device(device).type
    cfg = T.make_config(
        "cttgan", "tiny", data="memory", out=str(tmp / "placement"), device=device, iterations=2, label_key="behaviour"
    )
    trainer = T.Trainer(cfg, labelled_levels(seq_len=cfg.seq_len))
    assert trainer.x.device.type == want and trainer.c is not None and trainer.c.device.type == want
    assert {p.device.type for p in trainer.model.parameters()} == {want}
    Path(cfg.out).mkdir(parents=True)
    T.run(trainer, Path(cfg.out), progress=False)
    moments = [
        v
        for opt in trainer.opts.values()
        for state in opt.state.values()
        for v in state.values()
        if isinstance(v, torch.Tensor) and v.dim() > 0
    ]  # Adam's exp_avg / exp_avg_sq (its step is a scalar)
    assert moments and {v.device.type for v in moments} == {want}
    gen = load_run(cfg.out, device=device)
    assert {p.device.type for p in gen.model.parameters()} == {want}
    windows, labels = gen.sample_labelled(32, "high", seed=0)
    assert windows.shape == (32, cfg.seq_len, 2) and np.isfinite(windows).all() and (labels == 1).all()
    assert generate_main([cfg.out, "--n", "8", "--device", device, "--out", str(tmp / "placement.npy")]) == 0
    assert np.load(tmp / "placement.npy").shape == (8, cfg.seq_len, 2)
    return f"{len(moments)} optimiser moments and every weight on {want}; sampled 32 windows there"


def check_checkpoint_loads_on_cpu(tmp: Path, device: str) -> str:
    """A checkpoint written on the device loads on the CPU, samples the same windows, and resumes there."""
    cfg = T.make_config(
        "ttgan", "tiny", data="sines", out=str(tmp / "to_cpu"), device=device, iterations=4, checkpoint_every=0
    )
    run = T.train(cfg, stop_at=6, progress=False)  # paused inside the supervised phase, with a checkpoint
    payload = checkpoint.load(run, map_location="cpu")
    assert {t.device.type for t in _tensors_of(payload)} == {"cpu"}
    on_device = load_run(run, device).sample_labelled(16, seed=3)[0]
    on_cpu = load_run(run, "cpu").sample_labelled(16, seed=3)[0]
    assert np.allclose(on_device, on_cpu, rtol=1e-4, atol=1e-4), np.abs(on_device - on_cpu).max()
    T.resume(run, device="cpu", progress=False)
    summary = json.loads((run / "summary.json").read_text())
    assert summary["finished"] and summary["device"] == "cpu", summary
    return f"max |device - cpu| sample difference {np.abs(on_device - on_cpu).max():.2e}; resumed and finished on cpu"


def check_exact_resume(tmp: Path, device: str) -> str:
    """Paused and resumed on the device, a run ends bit-identical to the uninterrupted one (deterministic kernels)."""
    env = {**os.environ, "CUBLAS_WORKSPACE_CONFIG": ":4096:8"}  # what cuBLAS needs to be deterministic
    proc = subprocess.run(
        [sys.executable, str(HERE), "exact-resume", str(tmp / "resume"), device],
        env=env,
        capture_output=True,
        text=True,
        timeout=CHILD_TIMEOUT_S,
    )
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-3000:]
    return proc.stdout.strip().splitlines()[-1]


def check_torchrun_one_process(tmp: Path, device: str) -> str:
    """``torchrun --nproc-per-node 1`` trains through a process group (nccl on CUDA, gloo on CPU)."""
    out = tmp / "torchrun"
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--standalone",
        "--nproc-per-node",
        "1",
        str(HERE),
        "torchrun-train",
        str(out),
        device,
    ]
    proc = subprocess.run(
        cmd, env={**os.environ, "OMP_NUM_THREADS": "1"}, capture_output=True, text=True, timeout=CHILD_TIMEOUT_S
    )
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-3000:]
    seen = json.loads((out / "process_group.json").read_text())
    want = "nccl" if device.startswith("cuda") else "gloo"
    assert seen["backend"] == want and seen["all_reduce"] == 1.0, seen
    assert seen["device"] == ("cuda:0" if device.startswith("cuda") else "cpu"), seen
    summary = json.loads((out / "run" / "summary.json").read_text())
    assert summary["finished"] and summary["world_size"] == 1, summary
    return f"process group {seen['backend']} on {seen['device']}; all_reduce works; run finished"


CHECKS = {
    "device_placement": check_device_placement,
    "checkpoint_loads_on_cpu": check_checkpoint_loads_on_cpu,
    "exact_resume": check_exact_resume,
    "torchrun_one_process": check_torchrun_one_process,
}


# --- child processes ----------------------------------------------------------------------------
def _rows(run_dir: Path) -> list[dict[str, str]]:
    with (run_dir / "losses.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def _exact_resume_child(tmp: Path, device: str) -> int:
    torch.use_deterministic_algorithms(True)  # resume must be exact; kernels must not add their own noise
    kw = dict(data="sines", device=device, iterations=6, checkpoint_every=4)
    full = T.train(T.make_config("ttgan", "tiny", out=str(tmp / "full"), **kw), progress=False)
    part = T.train(T.make_config("ttgan", "tiny", out=str(tmp / "part"), **kw), stop_at=14, progress=False)
    T.resume(part, progress=False)  # from the checkpoint at step 12, inside the joint phase
    if _rows(part) != _rows(full):
        print("losses differ after resume", file=sys.stderr)
        return 1
    a, b = load_run(full).model.state_dict(), load_run(part).model.state_dict()
    differ = [k for k in a if not torch.equal(a[k], b[k])]
    if differ:
        print(f"weights differ after resume: {differ[:5]}", file=sys.stderr)
        return 1
    print(f"resumed at step 12 of 18 on {device}: {len(a)} weight tensors and every loss row identical")
    return 0


def _torchrun_child(tmp: Path, device: str) -> int:
    import torch.distributed as dist

    seen: dict[str, object] = {}
    group = T._process_group

    @contextlib.contextmanager
    def watched_group(cfg: T.TrainConfig) -> Iterator[None]:  # what the trainer's process group is, once it has one
        with group(cfg):
            seen.update(backend=dist.get_backend() if dist.is_initialized() else None, device=cfg.device)
            if dist.is_initialized():
                one = torch.ones(1, device=cfg.device)
                dist.all_reduce(one)  # a real collective: nccl creates its communicator only here
                seen["all_reduce"] = float(one.item())  # the sum over 1 process
            yield

    T._process_group = watched_group
    rc = cli.main(
        [
            "ttgan",
            "--data",
            "sines",
            "--preset",
            "tiny",
            "--iterations",
            "2",
            "--device",
            device,
            "--out",
            str(tmp / "run"),
            "--no-progress",
        ]
    )
    tmp.mkdir(parents=True, exist_ok=True)
    (tmp / "process_group.json").write_text(json.dumps(seen))
    return rc


if __name__ == "__main__":
    what, where, dev = sys.argv[1], Path(sys.argv[2]), sys.argv[3]
    child = {"exact-resume": _exact_resume_child, "torchrun-train": _torchrun_child}[what]
    sys.exit(child(where, dev))
