"""The single pneumatic soft finger (PSF) through the whole pipeline, no code changes:
the emulator's ``robot = "psf"`` → ``psg-collect --robot psf`` (virtual time, and real time
against ``python -m psg.sim --robot psf`` in its own process, the robot recognised from
INFO's channel count) → ``psg.dataset check`` → the loader with the declared groups →
``psg.experiment`` on the tiny preset. Real processes and byte paths throughout."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import psg.dataset as D
from psg.collect.robots import RobotError, robot, robot_for_device, sampler_sources
from psg.dataset.features import SINGLE_FINGER
from test_collect_e2e import check_ok, collect, port_args, sim

SCENARIOS = ("osc-free", "osc-tip", "rand-free", "rand-tip")
FORCE = ["force_x", "force_z"]  # the finger bends in the x-z plane: Fx and Fz, no Fy
MARKERS = [f"marker_f1_m{m:02d}_{a}" for m in range(1, 11) for a in ("x", "z")]


def experiment(capsys, *args: str) -> tuple[int, str, str]:
    """``python -m psg.experiment ARGS`` in this process (torch is imported once per session)."""
    from psg.experiment.__main__ import main

    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def psf_virtual(tmp_path_factory) -> Path:
    """Four PSF episodes recorded in virtual time (120 samples each: the tiny preset's 80 + 30)."""
    out = tmp_path_factory.mktemp("psf") / "ds"
    r = collect(
        "--emulate", "--robot", "psf", "--virtual-time", "--scenario", "all", "--samples", 120, "--out", out, "--quiet"
    )
    assert r.returncode == 0, r.stdout + r.stderr
    return out


def test_layout_declares_the_finger_groups():
    g = SINGLE_FINGER.groups
    assert g["inputs"] == ["flex_1", "pressure_1"]
    assert g["targets"] == {"force": FORCE, "markers": MARKERS}
    assert g["labels"] == ["scenario", "behaviour"]
    assert SINGLE_FINGER.n_features == 2 + 2 + 20
    assert {SINGLE_FINGER.units[n] for n in MARKERS} == {"mm"} and SINGLE_FINGER.units["pressure_1"] == "kPa"
    # every feature comes from a sampler column of the 1-channel rig
    psf = robot("psf")
    assert sampler_sources(psf)["pressure_1"] == "psoc.pressure0_kpa"
    assert sampler_sources(psf)["force_z"] == "loadcell.fz_n"
    assert len(sampler_sources(psf)) == SINGLE_FINGER.n_features


def test_robot_follows_info_and_refuses_a_contradiction():
    assert robot_for_device(1).name == "psf"
    assert robot_for_device(3).name == "psg"
    with pytest.raises(RobotError, match="INFO reports 1"):
        robot_for_device(1, "psg")
    with pytest.raises(RobotError, match="--robot"):
        robot_for_device(2)


def test_virtual_time_psf_dataset_checks_and_loads_with_its_groups(psf_virtual):
    check_ok(psf_virtual)
    info = json.loads((psf_virtual / "meta" / "info.json").read_text())
    assert info["groups"] == SINGLE_FINGER.to_json()["groups"]
    assert info["quality"]["duty_channels"] == 1 and "duty_2" not in info["quality"]["columns"]
    ds = D.load(psf_virtual)
    assert ds.feature_names == list(SINGLE_FINGER.names)
    assert [e.meta["scenario"] for e in ds.episodes] == list(SCENARIOS)
    assert {e.meta["robot"] for e in ds.episodes} == {"psf"}
    peak = {}
    for e in ds.episodes:
        assert e.data.shape == (120, 24)
        assert np.isfinite(e.data[:, ds.columns(["pressure_1", "flex_1"])]).all()
        assert np.nanstd(e.data[:, ds.columns(["pressure_1"])]) > 1.0  # the channel was actuated
        peak[e.meta["scenario"]] = np.nanmax(np.abs(e.data[:, ds.columns(FORCE)]))
    # the bulb stops the finger only in the tip scenarios
    for act in ("osc", "rand"):
        assert peak[f"{act}-tip"] > 1.0 > peak[f"{act}-free"], peak


def test_experiment_a_tiny_on_psf_names_its_groups(psf_virtual, tmp_path, capsys):
    code, _, err = experiment(
        capsys, "a", "--data", str(psf_virtual), "--preset", "tiny", "--runs", "1", "--out", str(tmp_path / "R")
    )
    assert code == 0, err[-3000:]
    report = (tmp_path / "R" / "report.md").read_text()
    assert "inputs = 2 features (flex_1, pressure_1)" in report
    assert "`force` (2)" in report and "`markers` (20)" in report
    results = json.loads((tmp_path / "R" / "results.json").read_text())
    assert results["groups"]["targets"] == {"force": FORCE, "markers": MARKERS}


def test_experiment_b_without_behaviour_labels_says_so(psf_virtual, tmp_path, capsys):
    ds = D.load(psf_virtual)  # the same PSF data, re-written with scenario labels only
    root = D.write_dataset(
        tmp_path / "nobeh",
        [e.data for e in ds.episodes],
        ds.feature_names,
        ds.units,
        ds.fps,
        [{"scenario": e.meta["scenario"]} for e in ds.episodes],
        groups=ds.groups,
    )
    code, out, err = experiment(capsys, "b", "--data", str(root), "--preset", "tiny", "--out", str(tmp_path / "R"))
    assert code == 2, out + err
    assert "'behaviour' label" in err and "this data set has none" in err


def test_real_time_psf_against_the_sim_process(tmp_path):
    with sim("--robot", "psf", "--behaviour", "tip", "--seed", "3") as (proc, ep):
        assert ep["n_channels"] == 1 and ep["robot"] == "psf"
        wrong = collect(
            *port_args(ep),
            "--robot",
            "psg",
            "--scenario",
            "osc-tip",
            "--samples",
            5,
            "--rate",
            20,
            "--out",
            tmp_path / "wrong",
            "--quiet",
        )
        assert wrong.returncode == 2 and "INFO reports 1" in wrong.stderr, wrong.stderr
        assert not (tmp_path / "wrong").exists()  # refused before the dataset was created
        out = tmp_path / "rt"
        r = collect(*port_args(ep), "--scenario", "osc-tip", "--samples", 15, "--rate", 20, "--out", out, "--quiet")
        assert r.returncode == 0, r.stdout + r.stderr
    check_ok(out)
    ds = D.load(out)
    assert ds.groups == SINGLE_FINGER.to_json()["groups"]
    (e,) = ds.episodes
    assert e.meta["robot"] == "psf" and e.meta["source"] == "rig" and e.data.shape == (15, 24)
    assert np.isfinite(e.data[:, ds.columns(["pressure_1", "flex_1"])]).all()
    assert np.isfinite(e.data[:, ds.columns(FORCE)]).any(axis=1).mean() > 0.5  # the load cell answered over RDT
