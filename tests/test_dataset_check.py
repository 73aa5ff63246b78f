"""``check`` finds corrupted, truncated and inconsistent datasets and says where."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import psg.dataset as D
from _dataset_util import dataset_cli, synthetic
from psg.dataset import files

EP1 = "data/episode_000001.parquet"


@pytest.fixture
def ds(tmp_path):
    root, _ = synthetic(tmp_path / "ds")
    assert D.check(root) == []
    return root


def _rewrite_episode(root, rel, table):
    """Replace an episode file and fix its checksum, so only the table's content is wrong."""
    pq.write_table(table, root / rel)
    index = files.read_index(root)
    for e in index:
        if e["file"] == rel:
            e["sha256"] = files.sha256_file(root / rel)
    files.write_index(root, index)


def test_valid_dataset_exits_zero(ds):
    out = dataset_cli("check", ds)
    assert out.returncode == 0 and "ok" in out.stdout


def test_flipped_byte_fails_the_checksum(ds):
    p = ds / EP1
    b = bytearray(p.read_bytes())
    b[len(b) // 2] ^= 0x01
    p.write_bytes(bytes(b))
    out = dataset_cli("check", ds)
    assert out.returncode == 1
    assert EP1 in out.stderr and "sha256" in out.stderr


def test_truncated_file_is_unreadable(ds):
    p = ds / EP1
    p.write_bytes(p.read_bytes()[:200])
    msgs = [str(x) for x in D.check(ds)]
    assert any(EP1 in m and "unreadable Parquet" in m for m in msgs)
    assert dataset_cli("check", ds).returncode == 1


def test_missing_file(ds):
    (ds / EP1).unlink()
    assert any("missing" in str(x) and EP1 in str(x) for x in D.check(ds))


def test_count_mismatch_against_index(ds):
    index = files.read_index(ds)
    index[2]["sample_count"] = 61
    files.write_index(ds, index)
    assert any("sample_count 61" in str(x) for x in D.check(ds))


def test_gap_in_episode_numbering(ds):
    index = files.read_index(ds)
    index[3]["episode_index"] = 5
    files.write_index(ds, index)
    assert any("without gaps" in str(x) for x in D.check(ds))


def test_frame_index_gap(ds):
    t = pq.read_table(ds / EP1)
    fi = t.column("frame_index").to_numpy().copy()
    fi[10:] += 1
    _rewrite_episode(ds, EP1, t.set_column(0, "frame_index", pa.array(fi)))
    msgs = [str(x) for x in D.check(ds)]
    assert any("frame_index not contiguous" in m and "row 10" in m for m in msgs)


def test_wrong_dtype_and_missing_column(ds):
    t = pq.read_table(ds / EP1)
    t = t.set_column(t.column_names.index("force_x"), "force_x", pa.array(np.zeros(t.num_rows, dtype=np.float32)))
    t = t.drop_columns(["flex_2"])
    _rewrite_episode(ds, EP1, t)
    msgs = " ".join(str(x) for x in D.check(ds))
    assert "'force_x' is float, expected double" in msgs and "'flex_2' missing" in msgs


def test_missing_value_without_flag_is_reported(ds):
    t = pq.read_table(ds / EP1)
    col = t.column("pressure_1").to_numpy().copy()
    col[4] = np.nan
    _rewrite_episode(ds, EP1, t.set_column(t.column_names.index("pressure_1"), "pressure_1", pa.array(col)))
    assert any("without the 'missing' flag" in str(x) for x in D.check(ds))


def test_info_json_that_does_not_parse_names_the_file(ds):
    (ds / "meta/info.json").write_text("{ not json")
    out = dataset_cli("check", ds)
    assert out.returncode == 1 and "meta/info.json" in out.stderr and "not valid JSON" in out.stderr
    with pytest.raises(D.DatasetFormatError, match="info.json"):
        D.load(ds)


def test_info_json_bad_field_is_named(ds):
    info = json.loads((ds / "meta/info.json").read_text())
    info["fps"] = "ten"
    (ds / "meta/info.json").write_text(json.dumps(info))
    with pytest.raises(D.DatasetFormatError, match="field 'fps'"):
        D.load(ds)


def test_index_line_that_does_not_parse(ds):
    with open(ds / "meta/episodes.jsonl", "a") as f:
        f.write('{"episode_index": 4, "file": ')
    msgs = [str(x) for x in D.check(ds)]
    assert msgs and "episodes.jsonl" in msgs[0] and "line 5" in msgs[0]


def test_orphan_file_and_not_a_dataset(ds, tmp_path):
    (ds / "data/episode_000009.parquet").write_bytes((ds / EP1).read_bytes())
    assert any("not in meta/episodes.jsonl" in str(x) for x in D.check(ds))
    out = dataset_cli("check", tmp_path / "nothing")
    assert out.returncode == 2 and "not a psg dataset" in out.stderr


def test_info_summary(ds):
    out = dataset_cli("info", ds, "--json")
    assert out.returncode == 0
    s = json.loads(out.stdout)
    assert s["episodes"] == 4 and s["samples"] == 240 and s["n_features"] == 99
    assert s["groups"]["inputs"] == 6 and s["groups"]["targets"] == {"force": 3, "markers": 90}
    assert s["per_scenario"]["osc-tip"]["samples"] == 60
    out = dataset_cli("info", ds)
    assert out.returncode == 0 and "rand-tip" in out.stdout


def test_info_on_a_healthy_dataset_reports_no_problem(ds):
    out = dataset_cli("info", ds)
    assert out.returncode == 0 and "NOT in a usable state" not in out.stdout
    assert json.loads(dataset_cli("info", ds, "--json").stdout)["problems"] == []


@pytest.mark.parametrize(
    "damage, words",
    [
        (lambda ds: (ds / EP1).write_bytes((ds / EP1).read_bytes()[:200]), "sha256 does not match"),
        (lambda ds: (ds / EP1).unlink(), "missing"),
        (
            lambda ds: (ds / "data/episode_000009.parquet").write_bytes((ds / EP1).read_bytes()),
            "not in meta/episodes.jsonl",
        ),
    ],
)
def test_info_on_a_broken_dataset_says_check_is_needed_and_exits_1(ds, damage, words):
    damage(ds)
    out = dataset_cli("info", ds)
    assert out.returncode == 1
    assert "NOT in a usable state" in out.stdout and "psg.dataset check" in out.stdout and words in out.stdout


def test_info_with_a_journal_left_by_a_crash_says_recover(ds):
    (ds / "journal").mkdir(exist_ok=True)
    (ds / "journal/episode_000004.psgj").write_bytes(b"PSGJ partial")
    out = dataset_cli("info", ds)
    assert out.returncode == 1
    assert "psg.dataset recover" in out.stdout and "NOT in a usable state" in out.stdout


def test_packed_episodes_share_one_file_and_check_validates_their_rows(tmp_path):
    arrays = [np.full((4, 2), float(k)) for k in range(5)]
    root = D.write_dataset(
        tmp_path / "p",
        arrays,
        ["p", "f"],
        {"p": "kPa", "f": "N"},
        10.0,
        [{"scenario": f"s{k % 2}"} for k in range(5)],
        groups={"inputs": ["p"], "targets": {"f": ["f"]}},
        packed=True,
    )
    assert [p.name for p in (root / "data").iterdir()] == ["packed_000000-000004.parquet"]
    assert D.check(root) == []
    ds = D.load(root, verify=True)
    assert [e.data[0, 0] for e in ds.episodes] == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert ds.episodes[3].quality.column("timestamp").to_pylist() == [0.0, 0.1, 0.2, 0.3]  # k / fps exactly
    index = files.read_index(root)
    index[2]["row_offset"] = 9  # rows that overlap episode 3's and leave a gap
    files.write_index(root, index)
    assert any("row_offset 9, expected 8" in str(x) for x in D.check(root))


def test_info_counts_duplicated_and_reordered_frames_apart_from_drops(ds):
    index = files.read_index(ds)
    for e in index:
        e.update(drops=1, duplicate_frames=2, reordered_frames=3)
    files.write_index(ds, index)
    s = json.loads(dataset_cli("info", ds, "--json").stdout)["per_scenario"]["osc-tip"]
    assert (s["drops"], s["duplicate_frames"], s["reordered_frames"]) == (1, 2, 3)
    out = dataset_cli("info", ds)
    assert "arrived twice: 8, out of order: 12" in out.stdout
