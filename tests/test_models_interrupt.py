"""Ctrl-C and SIGTERM during ``python -m psg.train``: the step under way finishes, a checkpoint of it is
saved, one line says how to resume, and the exit code is 128 + the signal. A real process, a real signal;
the test waits on the run's own output (losses.csv rows), never on a sleep."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from psg.gan import checkpoint
from psg.gan import train as T


def _wait_for_rows(path: Path, rows: int, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    """Until losses.csv holds ``rows`` data rows (the run is stepping), or the process ended."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"training ended early: {proc.communicate()}")
        if path.exists() and len(path.read_text().splitlines()) > rows:
            return
        time.sleep(0.05)  # polling pace for a file another process writes, not synchronisation
    raise AssertionError(f"no {rows} rows in {path} within {timeout} s")


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_saves_a_checkpoint_says_how_to_resume_and_exits_128_plus_signal(tmp_path: Path, sig, code) -> None:
    run = tmp_path / "run"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "psg.train",
            "timegan",
            "--data",
            "sines",
            "--preset",
            "tiny",
            "--iterations",
            "100000",
            "--checkpoint-every",
            "0",
            "--no-progress",
            "--out",
            str(run),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    _wait_for_rows(run / "losses.csv", 3, proc)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert f"Resume with: python -m psg.train --resume {run}" in lines[0]
    assert signal.Signals(sig).name in lines[0]
    saved = checkpoint.load(run)
    assert saved["step"] >= 3  # checkpoint_every 0: only the interrupt wrote it
    # the saved state continues: two more steps from there, exactly like any resume
    T.resume(run, stop_at=saved["step"] + 2, progress=False)
    assert checkpoint.load(run)["step"] == saved["step"] + 2


def test_library_call_in_a_thread_runs_without_signal_handlers(tmp_path: Path) -> None:
    import threading

    done: list[Path] = []
    before = signal.getsignal(signal.SIGINT)
    cfg = T.make_config("timegan", "tiny", data="sines", out=str(tmp_path / "r"), iterations=2)
    t = threading.Thread(target=lambda: done.append(T.train(cfg, progress=False)))
    t.start()
    t.join(timeout=300)
    assert done and checkpoint.load(done[0])["step"] == 6
    assert signal.getsignal(signal.SIGINT) is before  # nothing left behind
