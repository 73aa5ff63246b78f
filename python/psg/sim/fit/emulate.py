"""Re-emulate a recording: every episode run again on the virtual-time rig under a config,
driven by the recorded duties (or, without them, by duties that make the fitted regulator
follow the recorded pressure), its signals laid out in the recording's own columns."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from .recording import Recording, _marker_table
from .regulator import RegulatorModel


def emulator_columns(rec: Recording, robot: str, sampler_columns: list[str]) -> list[list[int] | None]:
    """Per recording feature: the sampler columns that reproduce it (one, or the force axes
    whose magnitude a lone force column is), None when the emulator has no such signal."""
    from psg._psg_io import feature_columns
    from psg.collect.robots import robot as robot_named

    layout = robot_named(robot).layout
    fcol = feature_columns(robot)
    idx = {c: i for i, c in enumerate(sampler_columns)}
    mapping: dict[str, list[int]] = {}
    emu_in = layout.groups["inputs"]
    for k, (p, f) in enumerate(zip(rec.pressure_names, rec.flex_names)):
        mapping[p] = [idx[fcol[f"pressure_{k + 1}"]]]
        mapping[f] = [idx[fcol[f"flex_{k + 1}"]]]
    assert all(n in fcol for n in emu_in)
    emu_markers = _marker_table(layout.targets["markers"])
    for f, finger in enumerate(rec.marker_names):
        for m, marker in enumerate(finger):
            for a, name in enumerate(marker):
                if f < len(emu_markers) and m < len(emu_markers[f]) and a < len(emu_markers[f][m]):
                    col = fcol.get(emu_markers[f][m][a])
                    if col in idx:
                        mapping[name] = [idx[col]]
    emu_force = [n for n in layout.targets["force"] if fcol.get(n) in idx]
    for name in rec.force_names:
        if name in emu_force:
            mapping[name] = [idx[fcol[name]]]
        elif len(rec.force_names) == 1:  # one force column: the magnitude of the load cell's force
            mapping[name] = [idx[fcol[n]] for n in emu_force]
    return [mapping.get(n) for n in rec.feature_names]


def episode_duties(rec: Recording, regulators: list[RegulatorModel]) -> list[np.ndarray]:
    """Per episode, the (T, C) duties to command: the recorded ones, else the inverted regulator's."""
    out = []
    for e in rec.episodes:
        if e.duty is not None:
            out.append(np.nan_to_num(e.duty, nan=0.0))
        else:
            out.append(np.column_stack([regulators[c].commands_for(e.pressure[:, c]) for c in range(rec.n_channels)]))
    return out


def reemulate(
    rec: Recording,
    config: str | Path,
    robot: str,
    regulators: list[RegulatorModel],
    *,
    seed: int = 0,
    episodes: list[int] | None = None,
    targets: bool = True,
) -> list[np.ndarray]:
    """Per episode (all, or those listed), the (T, F) re-emulated signals in the recording's
    feature order (NaN where the emulator has no such signal). ``targets=False`` leaves the load
    cell and the mocap off (pressure and flex only: faster)."""
    from psg.sim.runner import run_virtual

    duties = episode_duties(rec, regulators)

    def one(k: int) -> np.ndarray:
        e = rec.episodes[k]
        n = len(e.pressure)
        run = run_virtual(
            duties[k],
            config=str(config),
            seed=seed + k,
            robot=robot,
            behaviour=e.behaviour,
            rate_hz=rec.fps,
            ticks=n,
            loadcell=targets and e.force is not None,
            mocap=targets and e.markers is not None,
            tare=e.tared,
        )
        cols = emulator_columns(rec, robot, list(run["columns"]))
        values = np.full((n, len(rec.feature_names)), np.nan)
        ticks = np.asarray(run["tick"], int)
        rows = ticks - (ticks[0] if len(ticks) else 0)
        keep = rows < n
        for j, c in enumerate(cols):
            if c is None:
                continue
            v = run["values"][keep][:, c]
            values[rows[keep], j] = v[:, 0] if len(c) == 1 else np.sqrt(np.sum(v**2, axis=1))
        return values

    # Each episode is its own seeded virtual-time rig, run in Rust without the GIL: episodes run side by
    # side, one per core, and give the same values as one after another.
    which = list(range(len(rec.episodes)) if episodes is None else episodes)
    with ThreadPoolExecutor(max_workers=max(1, min(len(which), os.cpu_count() or 1))) as pool:
        return list(pool.map(one, which))
