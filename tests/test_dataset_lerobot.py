"""The LeRobot export read by LeRobot itself (``lerobot.datasets.lerobot_dataset.LeRobotDataset``).

Runs only where ``lerobot`` is importable; it is a large install, kept out of psg's own environment.
``bash scripts/test-lerobot.sh`` makes that environment (.venv-lerobot) and runs this file there
(docs/dataset.md, "Reading the export with LeRobot"); tested with lerobot 0.4.4."""

from __future__ import annotations

import numpy as np
import pytest

import psg.dataset as D
from _dataset_util import dataset_cli, open_writer, record_rows

lerobot_dataset = pytest.importorskip(
    "lerobot.datasets.lerobot_dataset",
    reason="lerobot is not installed here: `bash scripts/test-lerobot.sh` runs this file in an environment of its own",
)


def test_lerobot_reads_the_export(tmp_path, monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")  # a local dataset: nothing may be fetched
    root = tmp_path / "ds"
    with open_writer(root) as w:
        for s in ("osc-free", "rand-tip"):
            rec = w.begin_episode(scenario=s, behaviour=s.split("-")[1])
            record_rows(rec, 20)
            rec.save()
    out = dataset_cli("export", root, "--format", "lerobot", "--out", tmp_path / "lr")
    assert out.returncode == 0, out.stderr
    ds = lerobot_dataset.LeRobotDataset("local/psg-export", root=tmp_path / "lr")
    assert ds.num_episodes == 2 and ds.num_frames == 40 and ds.fps == 10
    ours = D.load(root)
    for episode, row in ((0, 0), (1, 7)):
        item = ds[20 * episode + row]
        assert int(item["episode_index"]) == episode and int(item["frame_index"]) == row
        assert item["task"] == ("osc-free", "rand-tip")[episode]
        np.testing.assert_allclose(
            item["observation.state"].numpy(), ours.episodes[episode].data[row].astype(np.float32), equal_nan=True
        )
        assert float(item["timestamp"]) == pytest.approx(row / 10)
        duties = np.column_stack([ours.episodes[episode].quality.column(f"duty_{i}").to_numpy() for i in (1, 2, 3)])
        np.testing.assert_allclose(item["action"].numpy(), duties[row].astype(np.float32))


def test_lerobot_history_stays_in_its_episode(tmp_path, monkeypatch):
    """``delta_timestamps`` (a frame and the one before it): LeRobot checks the deltas against fps
    and pads, never reads, across an episode boundary."""
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    root = tmp_path / "ds"
    with open_writer(root) as w:
        for s in ("osc-free", "osc-tip"):
            rec = w.begin_episode(scenario=s, behaviour=s.split("-")[1])
            record_rows(rec, 10, rng=np.random.default_rng(len(s)))
            rec.save()
    assert dataset_cli("export", root, "--format", "lerobot", "--out", tmp_path / "lr").returncode == 0
    ds = lerobot_dataset.LeRobotDataset(
        "local/psg-export", root=tmp_path / "lr", delta_timestamps={"observation.state": [-0.1, 0.0]}
    )
    ours = D.load(root).episodes[1].data.astype(np.float32)
    first = ds[10]  # episode 1, frame 0: the frame before it belongs to episode 0
    assert first["observation.state_is_pad"].tolist() == [True, False]
    np.testing.assert_allclose(first["observation.state"][1].numpy(), ours[0], equal_nan=True)
    later = ds[13]  # episode 1, frame 3
    assert later["observation.state_is_pad"].tolist() == [False, False]
    np.testing.assert_allclose(later["observation.state"].numpy(), ours[2:4], equal_nan=True)
