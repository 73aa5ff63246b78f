"""Export a dataset: the LeRobot v3.0 layout (sensor-only) or plain CSV.

LeRobot v3.0 (``codebase_version: "v3.0"``)::

    OUT/meta/info.json                            features, fps, path templates, totals
    OUT/meta/stats.json                           per-feature min/max/mean/std/count
    OUT/meta/tasks.parquet                        task (the scenario label, pandas index) -> task_index
    OUT/meta/episodes/chunk-000/file-000.parquet  one row per episode: length, tasks, row range
    OUT/data/chunk-000/file-000.parquet           all frames: observation.state, action, ...

``observation.state`` holds the features in layout order (float32 vector), ``action`` the
commanded duties when the dataset has them. Timestamps are positional
(``frame_index / fps``): psg rows are one per tick with no gaps, so this is exact and
LeRobot's timestamp tolerance check holds. Missing values stay NaN (and flagged in
``observation.flags``); pass ``drop_incomplete`` to leave out episodes marked incomplete.
"""

from __future__ import annotations

import csv
import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from .loader import Dataset, load

LEROBOT_CODEBASE_VERSION = "v3.0"
_DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
_EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"


def _prepare_out(out: Path) -> None:
    if out.exists() and any(out.iterdir()):
        raise FileExistsError(f"{out} is not empty; export into a new directory")
    out.mkdir(parents=True, exist_ok=True)


def export_lerobot(
    root: str | Path, out: str | Path, *, drop_incomplete: bool = False, robot_type: str = "psg"
) -> Path:
    ds = load(root, verify=True)
    out = Path(out)
    episodes = [e for e in ds.episodes if e.meta.get("complete") or not drop_incomplete]
    if not episodes:
        raise ValueError(f"{root}: no episodes to export")
    _prepare_out(out)
    duty_cols = [c for c in ds.episodes[0].quality.column_names if c.startswith("duty_")]
    tasks = list(dict.fromkeys(str(e.meta.get("scenario", "unlabelled")) for e in episodes))
    frames, ep_rows, start = [], [], 0
    for new_index, e in enumerate(episodes):
        n = len(e)
        fi = np.arange(n, dtype=np.int64)
        cols: dict[str, Any] = {
            "observation.state": _fixed_list(e.data.astype(np.float32)),
            "observation.flags": pa.array(e.quality.column("flags").to_numpy().astype(np.int64)),
            "timestamp": pa.array((fi / ds.fps).astype(np.float32)),
            "frame_index": pa.array(fi),
            "episode_index": pa.array(np.full(n, new_index, dtype=np.int64)),
            "index": pa.array(start + fi),
            "task_index": pa.array(np.full(n, tasks.index(str(e.meta.get("scenario", "unlabelled"))), dtype=np.int64)),
        }
        if duty_cols:
            duties = np.column_stack([e.quality.column(c).to_numpy() for c in duty_cols]).astype(np.float32)
            cols["action"] = _fixed_list(duties)
        frames.append(pa.table(cols))
        ep_rows.append(
            {
                "episode_index": new_index,
                "tasks": [tasks[int(cols["task_index"][0].as_py())]] if n else [],
                "length": n,
                "data/chunk_index": 0,
                "data/file_index": 0,
                "dataset_from_index": start,
                "dataset_to_index": start + n,
                "meta/episodes/chunk_index": 0,
                "meta/episodes/file_index": 0,
                "psg/episode_index": e.index,
                "psg/complete": bool(e.meta.get("complete")),
            }
        )
        start += n
    data = pa.concat_tables(frames)
    (out / "data/chunk-000").mkdir(parents=True)
    pq.write_table(data, out / _DATA_PATH.format(chunk_index=0, file_index=0))
    (out / "meta/episodes/chunk-000").mkdir(parents=True)
    pq.write_table(pa.Table.from_pylist(ep_rows), out / _EPISODES_PATH)
    pq.write_table(_tasks_table(tasks), out / "meta/tasks.parquet")
    features: dict[str, Any] = {
        "observation.state": {
            "dtype": "float32",
            "shape": [len(ds.feature_names)],
            "names": ds.feature_names,
            "units": ds.units,
        },
        "observation.flags": {"dtype": "int64", "shape": [1], "names": None},
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        "frame_index": {"dtype": "int64", "shape": [1], "names": None},
        "episode_index": {"dtype": "int64", "shape": [1], "names": None},
        "index": {"dtype": "int64", "shape": [1], "names": None},
        "task_index": {"dtype": "int64", "shape": [1], "names": None},
    }
    if duty_cols:
        features["action"] = {"dtype": "float32", "shape": [len(duty_cols)], "names": duty_cols}
    info = {
        "codebase_version": LEROBOT_CODEBASE_VERSION,
        "robot_type": robot_type,
        "total_episodes": len(episodes),
        "total_frames": start,
        "total_tasks": len(tasks),
        "chunks_size": 1000,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 500,
        "fps": int(ds.fps) if float(ds.fps).is_integer() else ds.fps,
        "splits": {"train": f"0:{len(episodes)}"},
        "data_path": _DATA_PATH,
        "video_path": None,
        "features": features,
        "psg": {
            "groups": ds.groups,
            "source_info": {k: ds.info.get(k) for k in ("psg_version", "calibration_hash", "source")},
        },
    }
    (out / "meta/info.json").write_text(json.dumps(info, indent=2) + "\n")
    (out / "meta/stats.json").write_text(json.dumps(_stats(ds, episodes, duty_cols), indent=2) + "\n")
    return out


def _tasks_table(tasks: list[str]) -> pa.Table:
    """``meta/tasks.parquet``: a ``task`` and a ``task_index`` column, with the pandas metadata that
    makes ``task`` the index when read by pandas. LeRobot reads the file with ``pandas.read_parquet``
    and names a frame's task by ``tasks.iloc[task_index].name``, the index label, so a plain column
    (pandas would number the rows instead) gives it the row number, not the task."""
    table = pa.table({"task": pa.array(tasks, pa.string()), "task_index": pa.array(range(len(tasks)), pa.int64())})
    pandas_meta = {
        "index_columns": ["task"],
        "column_indexes": [],
        "columns": [
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": None},
            {
                "name": "task_index",
                "field_name": "task_index",
                "pandas_type": "int64",
                "numpy_type": "int64",
                "metadata": None,
            },
        ],
        "creator": {"library": "psg"},
    }
    return table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})


def _fixed_list(x: np.ndarray) -> pa.FixedSizeListArray:
    return pa.FixedSizeListArray.from_arrays(pa.array(x.reshape(-1)), x.shape[1])


def _stats(ds: Dataset, episodes: list, duty_cols: list[str]) -> dict[str, Any]:
    def one(x: np.ndarray) -> dict[str, Any]:
        with warnings.catch_warnings():  # an all-missing feature gives NaN stats, not an error
            warnings.simplefilter("ignore", RuntimeWarning)
            return _moments(x)

    def _moments(x: np.ndarray) -> dict[str, Any]:
        return {
            "min": np.nanmin(x, axis=0).tolist(),
            "max": np.nanmax(x, axis=0).tolist(),
            "mean": np.nanmean(x, axis=0).tolist(),
            "std": np.nanstd(x, axis=0).tolist(),
            "count": [int(np.isfinite(x).all(axis=1).sum())],
        }

    out = {"observation.state": one(np.concatenate([e.data for e in episodes]))}
    if duty_cols:
        out["action"] = one(
            np.concatenate([np.column_stack([e.quality.column(c).to_numpy() for c in duty_cols]) for e in episodes])
        )
    return out


def export_csv(root: str | Path, out: str | Path) -> Path:
    """One CSV per episode (quality columns, then features; empty cell = missing) plus episodes.csv."""
    ds = load(root, verify=True)
    out = Path(out)
    _prepare_out(out)
    keys: list[str] = []
    for e in ds.episodes:
        q = e.quality
        name = f"episode_{e.index:06d}.csv"
        with open(out / name, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(q.column_names + ds.feature_names)
            qcols = [q.column(c).to_pylist() for c in q.column_names]
            for i in range(len(e)):
                w.writerow([_cell(c[i]) for c in qcols] + [_cell(v) for v in e.data[i]])
        keys += [k for k in e.meta if k not in keys]
    with open(out / "episodes.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(keys)
        for e in ds.episodes:
            w.writerow(
                [json.dumps(e.meta[k]) if isinstance(e.meta.get(k), (dict, list)) else e.meta.get(k, "") for k in keys]
            )
    (out / "info.json").write_text(
        json.dumps({k: ds.info[k] for k in ("fps", "feature_names", "units", "groups") if k in ds.info}, indent=2)
        + "\n"
    )
    return out


def _cell(v: Any) -> str:
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return ""
    return repr(float(v)) if isinstance(v, float) else str(v)
