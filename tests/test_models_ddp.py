"""torchrun with 2 CPU processes (gloo): DistributedDataParallel training keeps the replicas identical."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from psg.gan.generate import load_run


def test_torchrun_two_processes_on_gloo(tmp_path: Path) -> None:
    out = tmp_path / "ddp"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--standalone",
        "--nproc_per_node",
        "2",
        "-m",
        "psg.train",
        "ttgan",
        "--data",
        "sines",
        "--preset",
        "tiny",
        "--iterations",
        "3",
        "--out",
        str(out),
        "--no-progress",
    ]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["world_size"] == 2 and summary["finished"]
    assert summary["replicas_in_sync"]  # after 9 steps of different batches per process: gradients were averaged
    assert load_run(out).model.cfg.n_features == 5
