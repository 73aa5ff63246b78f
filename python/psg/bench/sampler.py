"""``python -m psg.bench sampler [--rate HZ] [--seconds S] [--json]``: sampler timing.

Runs the real sampler thread (Rust, absolute ``clock_nanosleep`` deadlines on
CLOCK_MONOTONIC, timer slack 1 ns, SCHED_FIFO with ``--fifo PRIO``) on an
in-memory synthetic source, while this process reads its batches through the
same ``read()`` path psg-collect uses.

Lateness = wake time - deadline, per tick. ``drift_ms`` is the last tick's wake
time minus its ideal time ``start + tick / rate``: a loop that sleeps relative
durations accumulates drift here; an absolute-deadline loop does not.
``span_drift_ms`` checks the same from the rows alone. Targets (issue 2): at
10 Hz p99 <= 0.5 ms and no cumulative drift; at 1 kHz p99 <= 0.2 ms.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

import numpy as np

#: drift (ms) above which the time line counts as drifting
DRIFT_LIMIT_MS = 1.0


def p99_target_ms(rate_hz: float) -> float:
    return 0.2 if rate_hz >= 1000 else 0.5


def run(rate_hz: float, seconds: float, channels: int, fifo: int | None = None) -> dict[str, Any]:
    from psg._psg_io import Sampler

    sampler = Sampler.synthetic(rate_hz=rate_hz, channels=channels, realtime_priority=fifo)
    ticks: list[np.ndarray] = []
    times: list[np.ndarray] = []
    sampler.start()
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        batch = sampler.read(timeout=0.1)
        ticks.append(batch["tick"])
        times.append(batch["host_time_s"])
    sampler.stop()
    rest = sampler.read(timeout=0)
    ticks.append(rest["tick"])
    times.append(rest["host_time_s"])
    stats = sampler.stats()
    tick = np.concatenate(ticks)
    host = np.concatenate(times)
    period = 1.0 / rate_hz
    span_drift_ms = (
        float(((host[-1] - host[0]) - (tick[-1] - tick[0]) * period) * 1e3) if len(tick) > 1 else float("nan")
    )
    target = p99_target_ms(rate_hz)
    return {
        "rate_hz": rate_hz,
        "seconds": seconds,
        "rows": int(len(tick)),
        "ticks": stats["ticks"],
        "p50_ms": round(stats["p50_ms"], 4),
        "p99_ms": round(stats["p99_ms"], 4),
        "max_ms": round(stats["max_ms"], 4),
        "overruns": stats["overruns"],
        "dropped_rows": stats["dropped_rows"],
        "drift_ms": round(stats["drift_ms"], 4),
        "span_drift_ms": round(span_drift_ms, 4),
        "timer_slack_reduced": stats["timer_slack_reduced"],
        "sched_fifo": stats["realtime"],
        "p99_target_ms": target,
        "target_met": stats["p99_ms"] <= target and abs(stats["drift_ms"]) <= DRIFT_LIMIT_MS,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m psg.bench sampler")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object")
    p.add_argument("--rate", type=float, default=10.0, help="tick rate, Hz (1-1000)")
    p.add_argument("--seconds", type=float, default=10.0, help="run time")
    p.add_argument("--channels", type=int, default=19, help="synthetic channels per row (19 = one 3-finger PSoC)")
    p.add_argument(
        "--fifo",
        type=int,
        default=None,
        metavar="PRIO",
        help="opt-in SCHED_FIFO priority 1-99 for the sampler thread (needs CAP_SYS_NICE; falls back quietly)",
    )
    a = p.parse_args(argv)
    if not 1 <= a.rate <= 1000 or a.seconds <= 0 or a.channels < 1:
        p.error("--rate must be 1-1000 Hz, --seconds > 0, --channels >= 1")
    r = run(a.rate, a.seconds, a.channels, a.fifo)
    if a.json:
        print(json.dumps(r))
        return 0
    from rich.table import Table

    from psg.util.console import print_table

    t = Table(
        "metric",
        "value",
        "target",
        title=f"sampler at {a.rate:g} Hz for {a.seconds:g} s (MonotonicClock, in-memory source)",
    )
    t.add_row("rows read", f"{r['rows']:,}", "")
    t.add_row("lateness p50", f"{r['p50_ms']:.3f} ms", "")
    t.add_row("lateness p99", f"{r['p99_ms']:.3f} ms", f"<= {r['p99_target_ms']} ms")
    t.add_row("lateness max", f"{r['max_ms']:.3f} ms", "")
    t.add_row("overruns (skipped ticks)", str(r["overruns"]), "")
    t.add_row("dropped rows", str(r["dropped_rows"]), "0")
    t.add_row("drift (last tick vs ideal)", f"{r['drift_ms']:.3f} ms", f"<= {DRIFT_LIMIT_MS} ms")
    t.add_row("drift over the rows' span", f"{r['span_drift_ms']:.3f} ms", "")
    t.add_row("timer slack reduced", str(r["timer_slack_reduced"]), "")
    t.add_row("SCHED_FIFO", str(r["sched_fifo"]), "opt-in (--fifo)")
    t.add_row("target met", str(r["target_met"]), "")
    print_table(t)
    return 0


if __name__ == "__main__":
    sys.exit(main())
