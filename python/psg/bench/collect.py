"""``python -m psg.bench collect [--json]``: cost of recording.

- ``write_s``: record a 12,000-sample gripper episode through the recorder (journal,
  then the atomic Parquet join), from rows already in memory;
- ``read_s``: load it back with ``psg.dataset.load``;
- ``cpu_percent_of_core``: CPU time of a ``psg-collect --port`` process recording at
  10 Hz (PSoC pty, load cell RDT/UDP, mocap NatNet/UDP) from ``python -m psg.sim`` in
  another process, divided by wall time, in the steady state (target under 5 %);
  ``cpu_percent_of_core_whole_process`` includes start-up, and
  ``emulator_cpu_percent_of_core`` is the emulator's own share. Without the native
  bridge it is reported as null with the reason.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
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
    from psg.dataset.features import GRIPPER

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


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a live process, every thread (``/proc/PID/stat``)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def bench_cpu(tmp: Path, seconds: float) -> dict[str, Any]:
    """CPU share of one core used by a real psg-collect process recording at 10 Hz from the
    emulator, which runs in its own process (``python -m psg.sim``) so that its CPU is not
    counted. ``cpu_percent_of_core`` is the steady state: from the first journaled rows
    to the last tick before the episode is saved (start-up imports excluded); the whole
    process life is reported too."""
    try:
        from psg import _psg_io
    except ImportError as e:
        return {"cpu_note": f"native module missing: {e}"}
    if not (hasattr(_psg_io, "Sampler") and hasattr(_psg_io, "Emulator")):
        return {"cpu_note": "the native bridge has no Sampler/Emulator yet; not measurable"}
    sim = subprocess.Popen(
        [sys.executable, "-m", "psg.sim"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        line = sim.stdout.readline() if sim.stdout else ""
        if not line:
            return {"cpu_note": "python -m psg.sim printed no endpoints"}
        ep = json.loads(line)
        root = tmp / "cpu"
        samples = max(int(seconds * 10), 1)
        cmd = [
            sys.executable,
            "-m",
            "psg.collect",
            "--port",
            ep["psoc"],
            "--loadcell",
            f"rdt://{ep['rdt']}",
            "--mocap",
            f"natnet://{ep['natnet']}",
            "--scenario",
            "osc-tip",
            "--samples",
            str(samples),
            "--out",
            str(root),
            "--quiet",
        ]
        t_start = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        journal, saved = root / "journal" / "episode_000000.psgj", root / "data" / "episode_000000.parquet"
        first = last = None  # (wall s, collect cpu s, emulator cpu s)
        ended = None  # (status, rusage) once reaped; Popen.poll() would reap it without the rusage
        while ended is None and not saved.exists():
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                ended = (status, usage)
                break
            try:
                if journal.exists() and journal.stat().st_size > 0:
                    last = (time.perf_counter(), _cpu_s(proc.pid), _cpu_s(sim.pid))
                    first = first or last
            except (FileNotFoundError, ProcessLookupError):  # it ended between the checks
                pass
            time.sleep(0.2)  # sampling interval of the measurement, not synchronisation
        status, usage = ended if ended is not None else os.wait4(proc.pid, 0)[1:]
        wall = time.perf_counter() - t_start
        proc.returncode = os.waitstatus_to_exitcode(status)
        err = ""
        if proc.stderr is not None:
            with proc.stderr:  # closed once read: nothing else closes it (the reaping above bypasses Popen)
                err = proc.stderr.read()
        if proc.returncode != 0:
            return {"cpu_note": f"psg-collect exited {proc.returncode}: {err.strip()[-300:]}"}
        if first is None or last is None or last[0] - first[0] < 1.0:
            return {"cpu_note": "the recording window was too short to measure"}
        span = last[0] - first[0]
        return {
            "cpu_percent_of_core": 100.0 * (last[1] - first[1]) / span,
            "cpu_window_s": round(span, 2),
            "cpu_percent_of_core_whole_process": 100.0 * (usage.ru_utime + usage.ru_stime) / wall,
            "emulator_cpu_percent_of_core": 100.0 * (last[2] - first[2]) / span,
            "cpu_note": None,
        }
    finally:
        sim.send_signal(signal.SIGINT)
        try:
            sim.wait(timeout=10)
        except subprocess.TimeoutExpired:
            sim.kill()
            sim.wait()
        for stream in (sim.stdin, sim.stdout):
            if stream is not None:
                stream.close()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m psg.bench collect")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object")
    p.add_argument("--cpu-seconds", type=float, default=10.0, help="length of the 10 Hz recording measured")
    a = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        write_s, read_s = bench_write_read(tmp)
        cpu_stats = bench_cpu(tmp, a.cpu_seconds)
    cpu, why = cpu_stats.get("cpu_percent_of_core"), cpu_stats.get("cpu_note")
    result: dict[str, Any] = {
        "cpu_percent_of_core": cpu,
        **{k: v for k, v in cpu_stats.items() if k != "cpu_percent_of_core"},
        "write_s": round(write_s, 4),
        "read_s": round(read_s, 4),
        "samples": N_SAMPLES,
    }
    if a.json:
        print(json.dumps(result))
    else:
        from rich.table import Table

        from psg.util.console import print_table

        t = Table("metric", "value", title="psg-collect / dataset")
        t.add_row("cpu % of one core at 10 Hz", "n/a" if cpu is None else f"{cpu:.2f} (target < 5)")
        if cpu is not None:
            t.add_row("  whole process, start-up included", f"{result['cpu_percent_of_core_whole_process']:.2f}")
            t.add_row("  emulator (another process)", f"{result['emulator_cpu_percent_of_core']:.2f}")
        if why:
            t.add_row("cpu note", why)
        t.add_row(f"write {N_SAMPLES} samples, s", f"{write_s:.3f}")
        t.add_row(f"read {N_SAMPLES} samples, s", f"{read_s:.3f}")
        print_table(t)
    return 0


if __name__ == "__main__":
    sys.exit(main())
