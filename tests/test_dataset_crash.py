"""Crash safety: a real recorder process killed with SIGKILL, torn journals, interrupted joins, resume."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

import psg.dataset as D
from _dataset_util import dataset_cli, open_writer, record_rows
from psg.dataset import files

REPO = Path(__file__).resolve().parents[1]

CHILD = textwrap.dedent(
    """
    import sys, time
    sys.path.insert(0, {tests!r})
    from _dataset_util import open_writer, record_rows
    w = open_writer({root!r})
    rec = w.begin_episode(scenario="rand-tip", behaviour="tip", actuation={{"pattern": "random"}}, seed=3)
    n = 0
    while True:                      # a 10 Hz recorder would add one row per tick; go faster
        record_rows(rec, 1, start=n)
        n += 1
        if n % 10 == 0:
            rec.update_stats({{"drops": n // 10, "overruns": 0, "crc_errors": 0}})
        print(n, flush=True)         # the parent kills us after it has seen enough rows
        time.sleep(0.002)
    """
)


def test_kill_9_mid_recording_recovers_every_acknowledged_row(tmp_path):
    root = tmp_path / "ds"
    code = CHILD.format(tests=str(REPO / "tests"), root=str(root))
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    seen = 0
    try:
        for line in child.stdout:
            seen = int(line)
            if seen >= 40:
                break
        child.send_signal(signal.SIGKILL)
    finally:
        child.wait(timeout=10)
        child.stdout.close()
    assert child.returncode == -signal.SIGKILL
    assert (root / "journal/episode_000000.psgj").exists()
    problems = D.check(root)
    assert any("unrecovered journal" in str(p) for p in problems)

    out = dataset_cli("recover", root)
    assert out.returncode == 0, out.stderr
    assert "episode 0: journal" in out.stdout
    assert D.check(root) == []
    ep = D.load(root).episodes[0]
    assert len(ep) >= seen  # nothing the recorder had appended is lost
    assert ep.meta["complete"] is False and ep.meta["end_reason"] == "recovered"
    assert ep.meta["scenario"] == "rand-tip" and ep.meta["seed"] == 3 and ep.meta["drops"] >= 4
    np.testing.assert_array_equal(ep.quality.column("frame_index").to_numpy(), np.arange(len(ep)))


def test_torn_journal_tail_keeps_the_good_prefix(tmp_path):
    root = tmp_path / "ds"
    w = open_writer(root)
    rec = w.begin_episode(scenario="osc-free")
    for i in range(10):
        record_rows(rec, 5, start=5 * i)
    rec.journal.close()
    w.close()  # the "process" dies here without save
    jpath = root / "journal/episode_000000.psgj"
    data = jpath.read_bytes()
    jpath.write_bytes(data[:-100])  # power cut in the middle of the last record
    done = D.recover(root)
    assert done[0].action == "journal" and done[0].samples == 45 and "truncated" in done[0].problem
    assert D.load(root).episodes[0].meta["recovery"]["discarded_bytes"] > 0
    assert D.check(root) == []


def test_corrupt_journal_record_stops_at_the_checksum(tmp_path):
    root = tmp_path / "ds"
    w = open_writer(root)
    rec = w.begin_episode(scenario="osc-free")
    for i in range(4):
        record_rows(rec, 5, start=5 * i)
    rec.journal.close()
    w.close()
    jpath = root / "journal/episode_000000.psgj"
    data = bytearray(jpath.read_bytes())
    data[-50] ^= 0xFF  # a flipped bit inside the last ROWS record
    jpath.write_bytes(bytes(data))
    done = D.recover(root)
    assert done[0].samples == 15 and "checksum" in done[0].problem


def test_crash_after_rename_before_index_keeps_the_whole_episode(tmp_path, monkeypatch):
    root = tmp_path / "ds"
    w = open_writer(root)
    rec = w.begin_episode(scenario="osc-tip")
    record_rows(rec, 30)
    real = files.write_index

    def crash(*a, **k):
        raise KeyboardInterrupt("power cut")

    monkeypatch.setattr(files, "write_index", crash)
    with pytest.raises(KeyboardInterrupt):
        rec.save()
    monkeypatch.setattr(files, "write_index", real)
    w.close()
    assert (root / "data/episode_000000.parquet").exists() and files.read_index(root) == []
    done = D.recover(root)
    assert done[0].action == "indexed"
    ep = D.load(root, verify=True).episodes[0]
    assert ep.meta["complete"] is True and len(ep) == 30
    assert D.check(root) == []


def test_resume_continues_numbering_and_recovers_first(tmp_path):
    root = tmp_path / "ds"
    with open_writer(root) as w:
        for _ in range(2):
            rec = w.begin_episode(scenario="osc-free")
            record_rows(rec, 10)
            rec.save()
    w = open_writer(root, resume=True)  # a crashed third episode
    rec = w.begin_episode(scenario="osc-free")
    record_rows(rec, 7)
    rec.journal.close()
    w.close()
    with open_writer(root, resume=True) as w:
        assert w.next_episode_index == 3  # the crashed one became episode 2
        rec = w.begin_episode(scenario="osc-free")
        record_rows(rec, 10)
        assert rec.save()["episode_index"] == 3
    ds = D.load(root)
    assert [e.index for e in ds.episodes] == [0, 1, 2, 3]
    assert [e.meta["complete"] for e in ds.episodes] == [True, True, False, True]
    assert D.check(root) == []


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"fps": 20.0}, "fps"), ({"calibration_hash": "cal-2"}, "calibration_hash")],
)
def test_resume_refuses_a_mismatch(tmp_path, kwargs, field):
    root = tmp_path / "ds"
    open_writer(root).close()
    with pytest.raises(D.DatasetMismatchError, match=field):
        open_writer(root, resume=True, **kwargs)


def test_resume_refuses_other_features(tmp_path):
    root = tmp_path / "ds"
    D.write_dataset(
        root,
        [np.zeros((3, 2))],
        ["p", "f"],
        {"p": "kPa", "f": "N"},
        10.0,
        [{}],
        groups={"inputs": ["p"], "targets": ["f"]},
    )
    with pytest.raises(D.DatasetMismatchError, match="feature_names"):
        open_writer(root, resume=True, calibration_hash=None)


def test_existing_dataset_without_resume_is_refused(tmp_path):
    root = tmp_path / "ds"
    open_writer(root).close()
    with pytest.raises(D.DatasetExistsError, match="--resume"):
        open_writer(root)


def test_fsync_happens_at_least_every_interval(tmp_path, monkeypatch):
    """The journal asks the kernel to persist within the interval even at a steady trickle of rows."""
    from psg.dataset import journal as J

    clock = [0.0]
    monkeypatch.setattr(J.time, "monotonic", lambda: clock[0])
    syncs = []
    real_fsync = os.fsync
    monkeypatch.setattr(J.os, "fsync", lambda fd: (syncs.append(clock[0]), real_fsync(fd)))
    w = J.JournalWriter(tmp_path / "j.psgj", {"columns": ["a"]}, fsync_interval_s=0.5)
    for _ in range(30):  # 3 s of rows at 10 Hz
        clock[0] += 0.1
        w.append_rows(np.zeros((1, 1)))
    gaps = np.diff(syncs)
    assert len(syncs) >= 5 and gaps.max() < 1.0  # the promise: at most 1 s unsynced
    w.close()
    assert len(J.read_journal(tmp_path / "j.psgj").rows) == 30


def test_parquet_has_page_checksums(tmp_path):
    root = tmp_path / "ds"
    with open_writer(root) as w:
        rec = w.begin_episode(scenario="osc-free")
        record_rows(rec, 5)
        rec.save()
    pq.read_table(root / "data/episode_000000.parquet", page_checksum_verification=True)
