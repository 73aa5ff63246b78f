"""Helpers of the plant-fit tests: emulator recordings with known (perturbed) parameters, and
such a recording exported as a single-finger rig's files and imported with docs/examples/psf.toml."""

from __future__ import annotations

from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

# a single finger whose every parameter the fitter should find differs from the shipped default;
# per-unit spreads off, so each value is this unit's own
PERTURBED_PSF = {
    "robot": "psf",
    "regulator.tau_s": 0.26,
    "board.pwm_high_mv": 5200,
    "regulator.gain_error_fs": 0.0,
    "pressure_sensor.offset_spread_fs": 0.0,
    "finger.spread": 0.0,
    "flex.unit_spread": 0.0,
    "finger.gain_rad_per_kpa": 0.0118,
    "finger.stiffening": 0.13,
    "flex.r_flat_kohm": 13.0,
    "flex.k_per_rad": 3.2,
    "flex.noise_mv": 4.0,
    "pressure_sensor.noise_fs": 0.004,
    "finger.bending_stiffness_nmm_per_rad": 700.0,
    "mocap.noise_mm": 0.15,
    "load_cell.noise_n": 0.07,
    "wear.slip_max_mm": 30.0,  # the plant's contact wear and bending friction (docs/emulator.md)
    "wear.flex_drift_max": 0.08,
    "hysteresis.friction_fraction": 0.03,
}


def write_config(path: Path, values: dict) -> Path:
    from psg.sim.fit.config import render

    path.write_text(render(values))
    return path


def record(out: Path, *, samples: int, robot: str = "psf", seed: int = 0, sim_config: Path | None = None) -> Path:
    """psg-collect --emulate --virtual-time --scenario all, in process."""
    from psg.collect.cli import main

    argv = ["--emulate", "--virtual-time", "--robot", robot, "--scenario", "all", "--samples", str(samples)]
    argv += ["--out", str(out), "--seed", str(seed), "--quiet"]
    if sim_config is not None:
        argv += ["--sim-config", str(sim_config)]
    assert main(argv) == 0
    return out


def export_psf_files(dataset: Path, out_dir: Path) -> list[Path]:
    """A psf recording as the single-finger rig's files (docs/examples/psf.toml): Pressure,
    Flex, one Force column (the load cell's magnitude, untared-looking as the rig's own),
    X_markers and Y_markers N x 10 in metres (the emulator's planar x, z); occlusion gaps
    interpolated, as a rig's exported files have them."""
    import psg.dataset as D

    ds = D.load(dataset)
    out_dir.mkdir(parents=True, exist_ok=True)
    c = {n: i for i, n in enumerate(ds.feature_names)}
    paths = []
    for e in ds.episodes:
        d = e.data
        xs = [c[f"marker_f1_m{m:02d}_x"] for m in range(1, 11)]
        zs = [c[f"marker_f1_m{m:02d}_z"] for m in range(1, 11)]
        arrays = {
            "Pressure": d[:, [c["pressure_1"]]],
            "Flex": d[:, [c["flex_1"]]],
            "Force": np.hypot(d[:, c["force_x"]], d[:, c["force_z"]])[:, None],
            "X_markers": d[:, xs] / 1000.0,
            "Y_markers": d[:, zs] / 1000.0,
        }
        for v in arrays.values():  # the rig's files are gap-filled (psf.toml: on_nan = "error")
            for j in range(v.shape[1]):
                bad = ~np.isfinite(v[:, j])
                if bad.any():
                    v[bad, j] = np.interp(np.flatnonzero(bad), np.flatnonzero(~bad), v[~bad, j])
        path = out_dir / f"psf_{e.meta['scenario'].replace('-', '_')}.npz"
        np.savez(path, **arrays)
        paths.append(path)
    return paths


def import_psf(files: list[Path], out: Path) -> Path:
    from psg.dataset.__main__ import main

    argv = ["import", *map(str, files), "--map", str(REPO / "docs/examples/psf.toml"), "--out", str(out)]
    assert main(argv) == 0
    return out
