"""``python -m psg.sim fit``: parameter recovery from emulator data with known parameters,
a fit of an imported single-finger data set that the emulator loads, and the error paths."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from _fit_util import PERTURBED_PSF, export_psf_files, import_psf, record, write_config

pytest.importorskip("psg._psg_io")

# what the fitter identifies from a psf recording with duties, force and markers
IDENTIFIABLE = [
    "regulator.tau_s",
    "board.pwm_high_mv",
    "finger.gain_rad_per_kpa",
    "finger.stiffening",
    "flex.r_flat_kohm",
    "flex.k_per_rad",
    "flex.noise_mv",
    "pressure_sensor.noise_fs",
    "finger.bending_stiffness_nmm_per_rad",
    "mocap.noise_mm",
    "load_cell.noise_n",
    "hysteresis.friction_fraction",
]
# identified only from long tip contact (minutes): at this test's length the fitter must say so
NEEDS_LONG_CONTACT = ["wear.slip_max_mm", "wear.flex_drift_max"]


def test_recovers_perturbed_parameters_within_10_percent(tmp_path: Path) -> None:
    from psg.sim.fit import fit, read_recording

    truth = write_config(tmp_path / "truth.toml", PERTURBED_PSF)
    ds = record(tmp_path / "rec", samples=1000, sim_config=truth)
    result = fit(read_recording(ds))
    by_key = {e.key: e for e in result.estimates}
    errors = {k: abs(by_key[k].value / PERTURBED_PSF[k] - 1) for k in IDENTIFIABLE}
    assert all(by_key[k].identified for k in IDENTIFIABLE), [k for k in IDENTIFIABLE if not by_key[k].identified]
    assert max(errors.values()) < 0.10, errors
    # what it cannot identify keeps the default, and says so
    assert not by_key["finger.natural_hz"].identified and by_key["finger.natural_hz"].value == 3.0
    for k in NEEDS_LONG_CONTACT:
        assert not by_key[k].identified and "not identifiable" in by_key[k].basis, by_key[k]


def test_episodes_re_emulated_side_by_side_match_one_at_a_time(tmp_path: Path) -> None:
    from psg.sim.fit import read_recording
    from psg.sim.fit.emulate import reemulate

    rec = read_recording(record(tmp_path / "rec", samples=200))
    config = write_config(tmp_path / "plant.toml", {"robot": "psf"})
    together = reemulate(rec, config, "psf", [], seed=3)
    alone = [reemulate(rec, config, "psf", [], seed=3, episodes=[k])[0] for k in range(len(rec.episodes))]
    assert len(together) == len(rec.episodes) == 4
    for a, b in zip(together, alone):
        np.testing.assert_array_equal(a, b)  # same seeds, same values, NaN where the emulator has no signal
    assert not np.array_equal(together[0], reemulate(rec, config, "psf", [], seed=4, episodes=[0])[0])


def test_fit_of_an_imported_single_finger_writes_a_config_the_emulator_loads(tmp_path: Path) -> None:
    from psg._psg_io import Emulator
    from psg.sim import run_virtual
    from psg.sim.fit.cli import main

    files = export_psf_files(record(tmp_path / "rec", samples=400), tmp_path / "files")
    ds = import_psf(files, tmp_path / "imported")
    out = tmp_path / "plant.toml"
    assert main([str(ds), "--out", str(out), "--no-compare"]) == 0
    text = out.read_text()
    assert 'robot = "psf"' in text
    # it loads in both places a config goes: the real-time emulator and a virtual-time run
    Emulator(str(out), robot="psf")
    run = run_virtual(np.full((20, 1), 0.6), config=str(out), robot="psf", loadcell=True, mocap=True)
    assert len(run["tick"]) == 20 and np.isfinite(run["values"]).any()
    # no duties in an import: the regulator keeps its default, and the report said so
    assert "tau_s = 0.2 " in text


def _fit_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "psg.sim", "fit", *args], capture_output=True, text=True, timeout=120)


def _write(root: Path, names: list[str], groups: dict, n: int) -> Path:
    from psg.dataset import write_dataset

    rng = np.random.default_rng(0)
    units = {k: "kPa" if "pressure" in k else "V" if "flex" in k else "N" for k in names}
    return write_dataset(
        root,
        [rng.normal(size=(n, len(names)))],
        names,
        units,
        10.0,
        [{"scenario": "osc-free", "behaviour": "free"}],
        groups=groups,
    )


def test_a_data_set_without_flex_is_refused_with_exit_2(tmp_path: Path) -> None:
    ds = _write(
        tmp_path / "d", ["pressure_1", "force_z"], {"inputs": ["pressure_1"], "targets": {"force": ["force_z"]}}, 500
    )
    r = _fit_cli(str(ds), "--out", str(tmp_path / "p.toml"))
    assert r.returncode == 2, r.stderr
    assert "no flex" in r.stderr and not (tmp_path / "p.toml").exists()


def test_a_data_set_without_pressure_is_refused_with_exit_2(tmp_path: Path) -> None:
    ds = _write(tmp_path / "d", ["flex_1", "force_z"], {"inputs": ["flex_1"], "targets": {"force": ["force_z"]}}, 500)
    r = _fit_cli(str(ds), "--out", str(tmp_path / "p.toml"))
    assert r.returncode == 2 and "no pressure" in r.stderr, r.stderr


def test_a_too_short_data_set_is_refused_with_exit_2(tmp_path: Path) -> None:
    names = ["pressure_1", "flex_1", "force_z"]
    ds = _write(tmp_path / "d", names, {"inputs": names[:2], "targets": {"force": ["force_z"]}}, 50)
    r = _fit_cli(str(ds), "--out", str(tmp_path / "p.toml"))
    assert r.returncode == 2 and "too short" in r.stderr, r.stderr
    assert not (tmp_path / "p.toml").exists()


def test_collect_refuses_a_bad_sim_config_before_writing(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[regulator]\ntau_s = -1.0\n")
    out = tmp_path / "never"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "psg.collect",
            "--emulate",
            "--virtual-time",
            "--scenario",
            "osc-free",
            "--samples",
            "5",
            "--out",
            str(out),
            "--sim-config",
            str(bad),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2, r.stderr
    assert "regulator.tau_s" in r.stderr and not out.exists()
