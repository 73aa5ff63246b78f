"""The LeRobot export read by LeRobot itself (``lerobot.datasets.lerobot_dataset.LeRobotDataset``).

Runs only where ``lerobot`` is importable; it is a large install, kept out of psg's own environment.
To run it (README, "Exporting to LeRobot")::

    python3 -m venv .venv-lerobot
    .venv-lerobot/bin/pip install -e . lerobot pytest pytest-timeout
    .venv-lerobot/bin/python -m pytest -ra tests/test_dataset_lerobot.py
"""

from __future__ import annotations

import numpy as np
import pytest

import psg.dataset as D
from _dataset_util import dataset_cli, open_writer, record_rows

lerobot_dataset = pytest.importorskip(
    "lerobot.datasets.lerobot_dataset",
    reason="lerobot is not installed here: see this file's docstring for the separate environment that runs it",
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
