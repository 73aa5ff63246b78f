"""psg-collect without the bridge: actuation patterns, the sampler-row mapping, bad-input exits."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from psg.collect.actuation import OscillatoryPattern, RandomPattern, make_pattern
from psg.collect.mapping import SAMPLER_AFTER_OVERRUN, SAMPLER_STALE_SOURCE_BASE, RowMapper, gripper_sources
from psg.collect.session import episode_counters, sampler_counters
from psg.dataset.features import FEATURE_NAMES, GRIPPER
from psg.dataset.schema import FLAG_MISSING, FLAG_OVERRUN, FLAG_TICK_DROPPED, source_stale_flag


def test_random_pattern_is_seeded_bounded_held_and_independent_per_finger():
    a, b, c = RandomPattern(seed=4), RandomPattern(seed=4), RandomPattern(seed=5)
    t = np.arange(0, 120, 0.1)
    da = np.array([a.duty_at(x) for x in t])
    assert np.array_equal(da, np.array([b.duty_at(x) for x in t]))
    assert not np.array_equal(da, np.array([c.duty_at(x) for x in t]))
    assert da.min() >= 0.50 and da.max() <= 0.78
    for k in range(3):  # holds between 1 and 5 s
        changes = t[1:][np.diff(da[:, k]) != 0]
        holds = np.diff(changes)
        assert holds.min() >= 1.0 - 0.1 and holds.max() <= 5.0 + 0.1
    assert not np.array_equal(da[:, 0], da[:, 1])
    assert a.to_json()["pattern"] == "random" and a.to_json()["seed"] == 4


def test_oscillatory_pattern_is_gradual_same_for_all_fingers_in_limits():
    p = OscillatoryPattern(seed=2, low=0.55, high=0.75)
    t = np.arange(0, 300, 0.1)
    d = np.array([p.duty_at(x) for x in t])
    assert np.all(d[:, 0] == d[:, 1]) and np.all(d[:, 1] == d[:, 2])
    assert d.min() >= 0.55 - 1e-12 and d.max() <= 0.75 + 1e-12 and d.max() > 0.74
    assert np.abs(np.diff(d[:, 0])).max() < 0.02  # gradual at 10 Hz
    assert make_pattern("osc", n_channels=3, seed=2, low=0.55, high=0.75).duty_at(33.3) == p.duty_at(33.3)
    with pytest.raises(ValueError):
        OscillatoryPattern(low=0.9, high=0.5)


def _columns(with_mocap: bool = False) -> list[str]:
    cols = (
        [f"psoc.pressure{i}_kpa" for i in range(3)]
        + [f"psoc.flex{i}_v" for i in range(3)]
        + [f"psoc.cmd_duty{i}" for i in range(3)]
    )
    cols += ["loadcell.fx_n", "loadcell.fy_n", "loadcell.fz_n", "loadcell.tx_nm"]
    if with_mocap:
        cols += ["mocap." + n.removeprefix("marker_") + "_mm" for n in FEATURE_NAMES if n.startswith("marker_")]
    return cols


def _batch(ticks, cols, flags=None, rng=None):
    rng = rng or np.random.default_rng(0)
    n = len(ticks)
    return {
        "tick": np.array(ticks, dtype=np.uint64),
        "host_time_s": 100.0 + np.array(ticks) * 0.1,
        "device_time_us": 5e6 + np.array(ticks) * 1e5,
        "values": rng.normal(size=(n, len(cols))),
        "ages_ms": np.full((n, 3), 4.0),
        "flags": np.array(flags if flags is not None else [0] * n, dtype=np.uint32),
    }


def test_mapping_maps_every_gripper_feature_by_name():
    cols = _columns(with_mocap=True)
    m = RowMapper(GRIPPER, cols, ["psoc", "loadcell", "mocap"], gripper_sources(), 3)
    assert m.unmapped == []
    b = _batch([0, 1], cols)
    feats, q = m.map(b)
    v = b["values"]
    assert feats[1, FEATURE_NAMES.index("pressure_2")] == v[1, cols.index("psoc.pressure1_kpa")]
    assert feats[0, FEATURE_NAMES.index("marker_f3_m10_z")] == v[0, cols.index("mocap.f3_m10_z_mm")]
    assert feats[0, FEATURE_NAMES.index("force_y")] == v[0, cols.index("loadcell.fy_n")]
    assert np.array_equal(q["duty_2"], v[:, cols.index("psoc.cmd_duty1")])
    assert np.array_equal(q["device_time_us"], b["device_time_us"]) and q["timestamp"][1] == pytest.approx(0.1)


def test_mapping_fills_skipped_ticks_and_blanks_stale_sources():
    cols = _columns()
    m = RowMapper(GRIPPER, cols, ["psoc", "loadcell"], gripper_sources(), 3)
    stale_loadcell = 1 << (SAMPLER_STALE_SOURCE_BASE + 1)
    feats, q = m.map(_batch([10, 11, 14], cols, flags=[0, stale_loadcell, SAMPLER_AFTER_OVERRUN]))
    assert q["frame_index"].tolist() == [0, 1, 2, 3, 4]
    fx = FEATURE_NAMES.index("force_x")
    assert np.isnan(feats[1, fx]) and np.isfinite(feats[1, 0])  # stale force left missing, pressure kept
    assert q["flags"][1] & source_stale_flag(1) and q["flags"][1] & FLAG_MISSING
    assert all(q["flags"][i] & FLAG_TICK_DROPPED for i in (2, 3)) and np.isnan(feats[2:4]).all()
    assert np.isnan(q["timestamp"][2]) and q["flags"][4] & FLAG_OVERRUN
    assert np.isnan(feats[:, FEATURE_NAMES.index("marker_f1_m01_x")]).all()  # no mocap: missing, flagged
    assert (q["flags"] & FLAG_MISSING).all()
    f2, q2 = m.map(_batch([14, 15], cols))  # a repeated tick is never recorded twice
    assert q2["frame_index"].tolist() == [5]


def test_a_row_the_sampler_dropped_counts_once_in_drops():
    # 5 rows dropped (buffer full) and 1 tick overrun: the mapper fills 6 placeholder rows for them.
    base = sampler_counters({"dropped_rows": 2, "overruns": 0, "sources": {"psoc": {"gaps": 1}}})
    now = sampler_counters(
        {"dropped_rows": 7, "overruns": 1, "sources": {"psoc": {"gaps": 3}, "loadcell": {"gaps": 1}}}
    )
    c = episode_counters(base, now, placeholders=6)
    assert c["drops"] == 6 + 3  # each lost row once, plus the frames the sources lost
    assert (c["placeholder_rows"], c["sampler_dropped_rows"], c["overruns"]) == (6, 5, 1)


def _cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "psg.collect", *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=60
    )


def test_missing_port_exits_3_and_writes_nothing(tmp_path):
    out = _cli(
        "--port", tmp_path / "ttyACM9", "--scenario", "osc-free", "--samples", "5", "--out", tmp_path / "ds", "--quiet"
    )
    assert out.returncode == 3
    assert "does not exist" in out.stderr
    assert json.loads(out.stdout)["exit_code"] == 3
    assert not (tmp_path / "ds").exists()


def test_usage_errors_exit_2(tmp_path):
    assert _cli("--scenario", "osc-free", "--out", tmp_path / "ds").returncode == 2  # no source
    assert _cli("--port", "x", "--scenario", "osc-free", "--out", tmp_path / "ds", "--virtual-time").returncode == 2
    assert _cli("--port", "x", "--scenario", "bogus", "--out", tmp_path / "ds").returncode == 2
