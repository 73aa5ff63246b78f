"""Ctrl-C and SIGTERM during ``python -m psg.experiment``: one line, exit 130/143, the finished runs kept
under REPORT_DIR/.resume; the same command again resumes, skipping them, and removes the store when the
report is written. A real process and a real signal; the waits are on the run's own files."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from _experiment_util import write_finger_dataset


def _wait_for(pattern: str, root: Path, proc: subprocess.Popen, timeout: float = 240.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"the experiment ended early: {proc.communicate()}")
        if list(root.glob(pattern)):
            return
        time.sleep(0.05)  # polling pace for files another process writes, not synchronisation
    raise AssertionError(f"no {pattern} under {root} within {timeout} s")


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_experiment_keeps_finished_runs_and_resumes(tmp_path: Path, sig, code) -> None:
    data = write_finger_dataset(tmp_path / "ds")
    out = tmp_path / "report"
    cmd = [
        sys.executable,
        "-m",
        "psg.experiment",
        "compensation",
        "--data",
        str(data),
        "--preset",
        "tiny",
        "--runs",
        "1",
        "--out",
        str(out),
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for(".resume/scores/*.json", out, proc)  # the first condition is finished and saved
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=240)
    assert proc.returncode == code, err
    last = err.strip().splitlines()[-1]
    assert "Traceback" not in err and signal.Signals(sig).name in last and "Run the same command again" in last
    kept = len(list((out / ".resume" / "scores").glob("*.json")))
    assert kept >= 1 and not (out / "report.md").exists()
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    assert f"resuming: {kept} finished runs" in again.stderr
    assert (out / "report.md").is_file() and not (out / ".resume").exists()
