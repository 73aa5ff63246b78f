"""``python -m psg.bench collect [--json]``: cost of recording.

- ``write_s``: record a 12,000-sample gripper episode through the recorder (journal,
  then the atomic Parquet join), from rows already in memory;
- ``read_s``: load it back with ``psg.dataset.load``;
- ``cpu_percent_of_core``: CPU time of a ``psg-collect --emulate`` process at 10 Hz
  divided by its wall time (target under 5 %). It needs the native bridge with the
  Sampler and Emulator; without them it is reported as null with the reason.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

N_SAMPLES = 12_000  # the paper's per-scenario length


def bench_write_read(tmp: Path, n: int = N_SAMPLES) -> tuple[float, float]:
    from psg.dataset import DatasetWriter, QualitySpec, load
    from psg.features import GRIPPER

    quality = QualitySpec(duty_channels=3, sources=("psoc", "loadcell", "mocap"), device_time=True)
    feats = np.random.default_rng(0).normal(size=(n, GRIPPER.n_features))
    fi = np.arange(n)
    t0 = time.perf_counter()
    with DatasetWriter(tmp / "ds", fps=10.0, quality=quality) as w:
        rec = w.begin_episode(scenario="osc-free", behaviour="free")
        for start in range(0, n, 10):  # batches of 10 rows, as a 10 Hz loop reading every second would
            s = slice(start, start + 10)
            rec.add(feats[s], {"frame_index": fi[s], "timestamp": fi[s] / 10.0, "device_time_us": fi[s] * 100_000})
        rec.save()
    write_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    ds = load(tmp / "ds")
    assert ds.episodes[0].data.shape == (n, GRIPPER.n_features)
    read_s = time.perf_counter() - t0
    return write_s, read_s


def bench_cpu(tmp: Path, seconds: float) -> tuple[float | None, str | None]:
    """CPU share of one core used by a real psg-collect process recording from the emulator."""
    try:
        from psg import _psg_io
    except ImportError as e:
        return None, f"native module missing: {e}"
    if not (hasattr(_psg_io, "Sampler") and hasattr(_psg_io, "Emulator")):
        return None, "the native bridge has no Sampler/Emulator yet; not measurable"
    samples = max(int(seconds * 10), 1)
    cmd = [sys.executable, "-m", "psg.collect", "--emulate", "--scenario", "osc-free", "--samples", str(samples), "--out", str(tmp / "cpu"), "--quiet"]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read() if proc.stderr else ""
    if proc.returncode != 0:
        return None, f"psg-collect exited {proc.returncode}: {err.strip()[-300:]}"
    # includes start-up (imports, emulator start); the emulator runs in the same process
    return 100.0 * (usage.ru_utime + usage.ru_stime) / wall, None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m psg.bench collect")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object")
    p.add_argument("--cpu-seconds", type=float, default=20.0, help="length of the 10 Hz CPU measurement")
    a = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        write_s, read_s = bench_write_read(tmp)
        cpu, why = bench_cpu(tmp, a.cpu_seconds)
    result: dict[str, Any] = {
        "cpu_percent_of_core": cpu,
        "cpu_note": why,
        "write_s": round(write_s, 4),
        "read_s": round(read_s, 4),
        "samples": N_SAMPLES,
    }
    if a.json:
        print(json.dumps(result))
    else:
        from rich.console import Console
        from rich.table import Table

        t = Table("metric", "value", title="psg-collect / dataset")
        t.add_row("cpu % of one core at 10 Hz", "n/a" if cpu is None else f"{cpu:.2f} (target < 5)")
        if why:
            t.add_row("cpu note", why)
        t.add_row(f"write {N_SAMPLES} samples, s", f"{write_s:.3f}")
        t.add_row(f"read {N_SAMPLES} samples, s", f"{read_s:.3f}")
        Console().print(t)
    return 0


if __name__ == "__main__":
    sys.exit(main())
