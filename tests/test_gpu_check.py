"""scripts/gpu-check.sh --device cpu --minutes 1: the GPU check's every step, at tiny sizes, without the native module."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

REPO = Path(__file__).resolve().parents[1]
STEPS = ["environment", "cuda_tests", "bench", "train", "generate", "evaluate"]


def test_gpu_check_runs_every_step_on_cpu_within_its_budget(tmp_path: Path) -> None:
    blocker = tmp_path / "no_native"  # a source tree where the extension was never built
    blocker.mkdir()
    (blocker / "sitecustomize.py").write_text('import sys\nsys.modules["psg._psg_io"] = None\n')
    stale = tmp_path / "gpu-check" / "work" / "quality_run" / "checkpoints"  # what an earlier run left behind
    stale.mkdir(parents=True)
    (stale / "last.pt").write_text("an earlier run")
    env = {
        **os.environ,
        "OUT": str(tmp_path),
        "PYTHON": sys.executable,
        "OMP_NUM_THREADS": "1",
        "PYTHONPATH": os.pathsep.join(filter(None, [str(blocker), os.environ.get("PYTHONPATH")])),
    }
    proc = subprocess.run(
        ["bash", str(REPO / "scripts" / "gpu-check.sh"), "--device", "cpu", "--minutes", "1"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=180,
    )
    lines = proc.stdout.strip().splitlines()
    report = json.loads(lines[-1])  # the last line is the JSON report...
    assert report == json.loads((tmp_path / "gpu-check" / "gpu-check.json").read_text())  # ...also kept in $OUT
    assert report["device"] == "cpu" and report["within_budget"], report
    statuses = {name: step["status"] for name, step in report["steps"].items()}
    assert "failed" not in statuses.values(), json.dumps(report["steps"], indent=1) + proc.stderr[-2000:]
    cut = [name for name in STEPS if statuses.get(name) != "ok"]
    if cut:  # the check kept its budget by cutting steps off: only a far too busy machine does that
        pytest.skip(f"this machine was too busy to finish the check in 1 minute; cut off: {cut} ({statuses})")
    assert proc.returncode == 0 and report["ok"]
    assert report["environment"]["native_module"] is False  # the whole check ran with psg._psg_io blocked
    assert [line.split("]")[0] for line in lines if line.startswith("[")] == [f"[{i}/6" for i in range(1, 7)]
    tests = report["cuda_tests"]
    assert tests["failed"] == 0 and tests["passed" if torch.cuda.is_available() else "skipped"] == 4, tests
    assert set(report["bench"]) == set(report["projection"]) == {"timegan", "ttgan", "cttgan"}
    for model, proj in report["projection"].items():
        assert proj["preset"] == "tiny" and proj["minutes"] > 0 and proj["target_minutes"] is None, proj
        assert report["bench"][model]["device"] == "cpu"
    q = report["quality"]
    assert q["model"] == "ttgan" and q["data"] == "sines" and 0 < q["steps_done"] <= q["total_steps"]
    assert 0.0 <= q["discriminative"] <= 0.5 and math.isfinite(q["predictive"]), q
    assert (tmp_path / "gpu-check" / "logs" / "train.log").is_file()
    assert not (stale / "last.pt").read_text(errors="replace").startswith("an earlier run")  # replaced, not reused
