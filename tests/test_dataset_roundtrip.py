"""Recording and synthetic writing round-trip through real Parquet files."""

from __future__ import annotations

import json

import numpy as np
import pytest

import psg.dataset as D
from _dataset_util import COLLECT_QUALITY, SCENARIOS, open_writer, record_rows, synthetic
from psg.dataset.features import FEATURE_NAMES, GRIPPER, GROUPS, FeatureLayout, LayoutError
from psg.dataset.schema import FLAG_MISSING


def test_gripper_layout_is_99_named_features_in_fixed_order():
    assert len(FEATURE_NAMES) == 99
    assert FEATURE_NAMES[:6] == ("pressure_1", "pressure_2", "pressure_3", "flex_1", "flex_2", "flex_3")
    assert FEATURE_NAMES[6:9] == ("marker_f1_m01_x", "marker_f1_m01_y", "marker_f1_m01_z")
    assert FEATURE_NAMES[-4:] == ("marker_f3_m10_z", "force_x", "force_y", "force_z")
    assert GRIPPER.units["pressure_2"] == "kPa" and GRIPPER.units["flex_1"] == "V"
    assert GRIPPER.units["marker_f2_m05_y"] == "mm" and GRIPPER.units["force_z"] == "N"
    assert sorted(GROUPS["inputs"]) == sorted(["flex_1", "flex_2", "flex_3", "pressure_1", "pressure_2", "pressure_3"])
    assert len(GROUPS["targets"]["markers"]) == 90 and GROUPS["targets"]["force"] == ["force_x", "force_y", "force_z"]
    assert GROUPS["labels"] == ["scenario", "behaviour"]


def test_layout_rejects_bad_groups():
    with pytest.raises(LayoutError, match="unknown"):
        FeatureLayout(names=("a", "b"), units={"a": "V", "b": "N"}, groups={"inputs": ["a"], "targets": {"f": ["c"]}})
    with pytest.raises(LayoutError, match="both input and target"):
        FeatureLayout(
            names=("a", "b"), units={"a": "V", "b": "N"}, groups={"inputs": ["a"], "targets": {"f": ["a", "b"]}}
        )
    with pytest.raises(LayoutError, match="unit"):
        FeatureLayout(names=("a",), units={}, groups={"inputs": ["a"], "targets": ["a"]})


def test_write_dataset_round_trip_and_info(tmp_path):
    root, arrays = synthetic(tmp_path / "ds")
    arrays[1][3, 7] = np.nan  # also a missing value after writing: re-write with it
    root2 = tmp_path / "ds2"
    D.write_dataset(
        root2, arrays, GRIPPER.names, GRIPPER.units, 10.0, [{"scenario": s, "behaviour": s[-3:]} for s in SCENARIOS]
    )
    ds = D.load(root2, verify=True)
    assert ds.fps == 10.0 and ds.feature_names == list(FEATURE_NAMES) and ds.groups == GROUPS
    assert [e.meta["scenario"] for e in ds.episodes] == SCENARIOS
    for got, want in zip(ds.episodes, arrays):
        np.testing.assert_array_equal(got.data, want)  # NaN compares equal positionally here
        assert got.data.dtype == np.float64
    flags = ds.episodes[1].quality.column("flags").to_numpy()
    assert flags[3] & FLAG_MISSING and not (flags[np.arange(60) != 3] & FLAG_MISSING).any()
    info = json.loads((root2 / "meta/info.json").read_text())
    assert info["fps"] == 10.0 and len(info["feature_names"]) == 99 and info["units"]["force_x"] == "N"
    assert info["dtypes"]["flex_1"] == "float64" and info["groups"]["targets"]["force"] == [
        "force_x",
        "force_y",
        "force_z",
    ]
    assert D.check(root2) == []


def test_write_dataset_other_robot_needs_groups(tmp_path):
    with pytest.raises(D.DatasetFormatError, match="groups"):
        D.write_dataset(tmp_path / "x", [np.zeros((5, 2))], ["p", "f"], {"p": "kPa", "f": "N"}, 10.0, [{}])
    D.write_dataset(
        tmp_path / "y",
        [np.zeros((5, 2))],
        ["p", "f"],
        {"p": "kPa", "f": "N"},
        10.0,
        [{}],
        groups={"inputs": ["p"], "targets": {"force": ["f"]}},
    )
    ds = D.load(tmp_path / "y")
    assert ds.groups["targets"] == {"force": ["f"]} and ds.episodes[0].data.shape == (5, 2)


def test_recorder_writes_quality_columns_and_meta(tmp_path):
    with open_writer(tmp_path / "ds") as w:
        rec = w.begin_episode(
            scenario="osc-tip",
            behaviour="tip",
            actuation={"pattern": "oscillatory", "period_s": 30},
            seed=7,
            firmware={"version": "1.2.3"},
        )
        feats = np.concatenate([record_rows(rec, 25), record_rows(rec, 15, start=25)])
        rec.update_stats({"drops": 2, "overruns": 1, "crc_errors": 3})
        entry = rec.save()
    assert entry["sample_count"] == 40 and entry["complete"] is True and entry["episode_index"] == 0
    assert not (tmp_path / "ds/journal/episode_000000.psgj").exists()
    ds = D.load(tmp_path / "ds", verify=True)
    ep = ds.episodes[0]
    np.testing.assert_array_equal(ep.data, feats)
    assert ep.quality.column_names == COLLECT_QUALITY.columns
    assert ep.quality.column("device_time_us").to_pylist()[:2] == [1000, 101000]
    assert str(ep.quality.schema.field("flags").type) == "uint32"
    for key, want in [
        ("scenario", "osc-tip"),
        ("behaviour", "tip"),
        ("seed", 7),
        ("drops", 2),
        ("overruns", 1),
        ("crc_errors", 3),
        ("calibration_hash", "cal-1"),
    ]:
        assert ep.meta[key] == want
    assert ep.meta["actuation"]["period_s"] == 30 and ep.meta["firmware"] == {"version": "1.2.3"}
    assert ep.meta["software_version"].startswith("psg ") and "T" in ep.meta["start_wall_time"]
    assert D.check(tmp_path / "ds") == []


def test_recorder_rejects_bad_rows(tmp_path):
    with open_writer(tmp_path / "ds") as w:
        rec = w.begin_episode(scenario="osc-free")
        with pytest.raises(ValueError, match="99 columns"):
            rec.add(np.zeros((2, 98)), {"frame_index": [0, 1], "timestamp": [0, 0.1]})
        with pytest.raises(ValueError, match="unknown quality"):
            rec.add(np.zeros((1, 99)), {"frame_index": 0, "timestamp": 0, "bogus": 1})
        with pytest.raises(ValueError, match="required"):
            rec.add(np.zeros((1, 99)), {"timestamp": 0})


def test_second_writer_is_refused_while_first_holds_the_lock(tmp_path):
    with open_writer(tmp_path / "ds"):
        with pytest.raises(D.DatasetLockedError):
            open_writer(tmp_path / "ds", resume=True)
