"""``python -m psg.bench sim [--json] [--seconds S] [--plant-steps N]``: emulator speed.

- ``virtual_samples_per_s``: rows per second of wall time in virtual time, the
  rig and the host's sampler in lockstep through the full byte path (firmware
  encodes frames into an in-memory transport, the host's PsocLink decodes them;
  10 Hz rows, the device streaming at 100 Hz), with a duty staircase.
- ``plant_steps_per_s``: fixed 1 ms plant steps per second, the plant alone.
- ``paper_dataset_s``: the projected wall time of 4 scenarios x 12,000 samples
  at 10 Hz (the issue's budget: under 120 s).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

PAPER_SAMPLES = 4 * 12_000


def measure(seconds: float, plant_steps: int, seed: int) -> dict[str, float]:
    from psg._psg_io import plant_run
    from psg.sim import run_virtual

    ticks = int(seconds * 10)
    levels = np.linspace(0.5, 0.78, 8)
    duties = np.repeat(levels[:, None], 3, axis=1)
    hold = max(1, ticks // len(levels))
    t0 = time.perf_counter()
    run = run_virtual(duties, seed=seed, rate_hz=10.0, hold_ticks=hold)
    virtual_s = time.perf_counter() - t0
    rows = len(run["tick"])
    t0 = time.perf_counter()
    plant_run(plant_steps, seed=seed)
    plant_s = time.perf_counter() - t0
    vps = rows / virtual_s
    return {
        "virtual_samples_per_s": vps,
        "virtual_rows": float(rows),
        "virtual_wall_s": virtual_s,
        "plant_steps_per_s": plant_steps / plant_s,
        "plant_steps": float(plant_steps),
        "paper_dataset_s": PAPER_SAMPLES / vps,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m psg.bench sim", description=__doc__.split("\n\n")[0])
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--seconds", type=float, default=600.0, help="rig time of the virtual run, s")
    p.add_argument("--plant-steps", type=int, default=1_000_000, help="plant steps of the plant-only run")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    r = measure(args.seconds, args.plant_steps, args.seed)
    if args.json:
        print(json.dumps(r))
        return 0
    from rich.table import Table

    from psg.util.console import print_table

    t = Table(title="psg.bench sim (emulator, this machine)")
    t.add_column("metric")
    t.add_column("value", justify="right")
    t.add_row("virtual_samples_per_s", f"{r['virtual_samples_per_s']:,.0f}")
    t.add_row("  rows / wall s", f"{r['virtual_rows']:,.0f} / {r['virtual_wall_s']:.2f}")
    t.add_row("plant_steps_per_s", f"{r['plant_steps_per_s']:,.0f}")
    t.add_row("paper data set (48,000 rows), s", f"{r['paper_dataset_s']:.1f} (budget 120)")
    print_table(t)
    return 0


if __name__ == "__main__":
    sys.exit(main())
