"""Export to the LeRobot v3.0 layout and to CSV."""

from __future__ import annotations

import csv
import json

import numpy as np
import pyarrow.parquet as pq

from _dataset_util import dataset_cli, open_writer, record_rows, synthetic
from psg.dataset.features import FEATURE_NAMES


def test_lerobot_v3_layout(tmp_path):
    root = tmp_path / "ds"
    with open_writer(root) as w:
        for s in ("osc-free", "rand-tip"):
            rec = w.begin_episode(scenario=s, behaviour=s[-3:].strip("-"))
            record_rows(rec, 20)
            rec.save()
    out = dataset_cli("export", root, "--format", "lerobot", "--out", tmp_path / "lr")
    assert out.returncode == 0, out.stderr
    lr = tmp_path / "lr"
    info = json.loads((lr / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 10 and info["video_path"] is None
    assert info["total_episodes"] == 2 and info["total_frames"] == 40 and info["total_tasks"] == 2
    assert info["features"]["observation.state"]["names"] == list(FEATURE_NAMES)
    assert info["features"]["action"]["shape"] == [3]
    data = pq.read_table(lr / "data/chunk-000/file-000.parquet")
    assert data.num_rows == 40
    ts = data.column("timestamp").to_numpy()
    fi = data.column("frame_index").to_numpy()
    np.testing.assert_allclose(ts, fi / 10.0, atol=1e-6)  # positional timestamps, LeRobot's check holds
    assert data.column("index").to_pylist() == list(range(40))
    eps = pq.read_table(lr / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [(e["dataset_from_index"], e["dataset_to_index"]) for e in eps] == [(0, 20), (20, 40)]
    tasks = pq.read_table(lr / "meta/tasks.parquet").to_pylist()
    assert [t["task"] for t in tasks] == ["osc-free", "rand-tip"]
    stats = json.loads((lr / "meta/stats.json").read_text())
    assert len(stats["observation.state"]["min"]) == 99
    state = np.array(data.column("observation.state").to_pylist())
    assert state.shape == (40, 99)
    again = dataset_cli("export", root, "--format", "lerobot", "--out", lr)
    assert again.returncode == 1 and "not empty" in again.stderr


def test_csv_export(tmp_path):
    root, arrays = synthetic(tmp_path / "ds", lengths=(5, 6))
    out = dataset_cli("export", root, "--format", "csv", "--out", tmp_path / "csv")
    assert out.returncode == 0, out.stderr
    with open(tmp_path / "csv/episode_000001.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0][:3] == ["frame_index", "timestamp", "flags"] and rows[0][3:] == list(FEATURE_NAMES)
    assert len(rows) == 7
    np.testing.assert_array_equal(np.array(rows[1:], dtype=float)[:, 3:], arrays[1])
    with open(tmp_path / "csv/episodes.csv") as f:
        idx = list(csv.DictReader(f))
    assert [r["scenario"] for r in idx] == ["osc-free", "osc-tip"]
