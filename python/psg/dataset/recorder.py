"""Recording episodes into a dataset: ``DatasetWriter.create -> begin_episode -> add -> save``.

The writer holds the dataset lock for its lifetime. Each episode is journaled while it
records (see :mod:`psg.dataset.journal`) and joins the dataset atomically on ``save``:
Parquet to a temp file, fsync, rename, then the index is rewritten (temp, fsync,
rename), then the journal is removed. A crash at any point leaves either a journal
that :func:`psg.dataset.recover` turns into an incomplete episode, or a joined episode.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import os
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pyarrow.parquet as pq

import psg
from psg.dataset.features import GRIPPER, FeatureLayout

from . import files
from .errors import DatasetExistsError, DatasetFormatError, DatasetMismatchError
from .join import join_episode
from .journal import JournalWriter
from .schema import QualitySpec, missing_flags, rows_to_table

PACKED_META_KEY = b"psg.episodes"  # a packed file's metadata: the index entries of the episodes it holds


def software_version() -> str:
    return f"psg {psg.__version__}"


def make_info(
    layout: FeatureLayout, fps: float, quality: QualitySpec, *, calibration_hash: str | None, source: str
) -> dict[str, Any]:
    return {
        "format": files.FORMAT_NAME,
        "format_version": files.FORMAT_VERSION,
        "psg_version": psg.__version__,
        "fps": float(fps),
        **layout.to_json(),
        "quality": quality.to_json(),
        "calibration_hash": calibration_hash,
        "source": source,
        "data_path": "data/episode_{episode_index:06d}.parquet",
    }


class DatasetWriter:
    """A dataset directory opened for recording (created, or resumed with checks)."""

    def __init__(
        self,
        root: str | Path,
        *,
        layout: FeatureLayout = GRIPPER,
        fps: float,
        quality: QualitySpec,
        calibration_hash: str | None = None,
        source: str = "psg-collect",
        resume: bool = False,
    ) -> None:
        self.root = Path(root)
        self.layout, self.fps, self.quality = layout, float(fps), quality
        self.calibration_hash = calibration_hash
        self._stack = contextlib.ExitStack()
        exists = files.info_path(self.root).exists()
        if exists and not resume:
            raise DatasetExistsError(f"{self.root} already holds a dataset; pass --resume to add episodes to it")
        if not exists and self.root.exists() and any(p.name != "meta" for p in self.root.iterdir()):
            raise DatasetExistsError(f"{self.root} exists and is not a psg dataset; choose an empty or new directory")
        self.root.mkdir(parents=True, exist_ok=True)
        self._stack.enter_context(files.dataset_lock(self.root))
        try:
            if exists:
                self._check_resume()
                from .recover import recover_locked  # a crashed earlier run: its journals first

                recover_locked(self.root)
                self.index = files.read_index(self.root)
            else:
                (self.root / "data").mkdir(exist_ok=True)
                files.write_info(
                    self.root, make_info(layout, fps, quality, calibration_hash=calibration_hash, source=source)
                )
                self.index = []
                files.write_index(self.root, self.index)
        except BaseException:
            self._stack.close()
            raise

    def _check_resume(self) -> None:
        info = files.read_info(self.root)
        path = files.info_path(self.root)
        mine = make_info(self.layout, self.fps, self.quality, calibration_hash=self.calibration_hash, source="")
        for key in ("fps", "feature_names", "units", "calibration_hash"):
            if info.get(key) != mine[key]:
                theirs = info.get(key)
                if isinstance(theirs, list):
                    theirs, ours = f"{len(theirs)} features", f"{len(mine[key])} features"
                else:
                    ours = mine[key]
                raise DatasetMismatchError(
                    f"{path}: field {key!r} is {theirs!r} in the dataset but {ours!r} now; refusing to resume"
                )
        if info["quality"].get("columns") != self.quality.columns:
            raise DatasetMismatchError(
                f"{path}: field 'quality.columns' differs from this recording; refusing to resume"
            )

    @property
    def next_episode_index(self) -> int:
        return max((e["episode_index"] for e in self.index), default=-1) + 1

    def add_complete_episodes(
        self, episodes: Sequence[np.ndarray], metas: Sequence[Mapping[str, Any]], *, end_reason: str
    ) -> list[dict[str, Any]]:
        """Join already-complete arrays (synthetic windows, imports) as episodes packed into ONE Parquet
        file, rows in episode order; each index entry names its rows by ``row_offset`` and ``sample_count``.

        Nothing is journaled (there is no recording to lose) and the index is rewritten once, so
        thousands of short windows cost one file, not one file, fsync and index rewrite each.
        ``timestamp`` is ``frame_index / fps``: an exact multiple of the sample period."""
        if len(episodes) != len(metas):
            raise ValueError(f"{len(episodes)} episodes but {len(metas)} label dicts")
        first = self.next_episode_index
        chunks, entries, offset = [], [], 0
        for k, (data, meta) in enumerate(zip(episodes, metas)):
            data = np.asarray(data, dtype=np.float64)
            if data.ndim != 2 or data.shape[1] != self.layout.n_features:
                raise ValueError(f"each episode must be (T, {self.layout.n_features}), got {data.shape}")
            t = np.arange(len(data))
            chunks.append(quality_rows(self.layout, self.quality, data, {"frame_index": t, "timestamp": t / self.fps}))
            entries.append(
                {
                    "drops": 0,
                    "overruns": 0,
                    "crc_errors": 0,
                    "episode_index": first + k,
                    "software_version": software_version(),
                    "calibration_hash": self.calibration_hash,
                    **dict(meta),
                    "complete": True,
                    "end_reason": end_reason,
                    "row_offset": offset,
                    "sample_count": len(data),
                }
            )
            offset += len(data)
        if not entries:
            return []
        rows = np.concatenate(chunks)
        rel = files.packed_file(first, first + len(entries) - 1)
        table = rows_to_table(
            rows, self.layout, self.quality, {PACKED_META_KEY: json.dumps(entries, sort_keys=True).encode()}
        )
        final = self.root / rel
        final.parent.mkdir(parents=True, exist_ok=True)
        tmp = final.with_name(f".{final.name}.tmp")
        pq.write_table(table, tmp, compression="zstd", write_page_checksum=True)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        digest = files.sha256_file(tmp)
        os.replace(tmp, final)
        files.fsync_dir(final.parent)
        joined = [{**e, "file": rel, "sha256": digest} for e in entries]
        self.index[:] = sorted(self.index + joined, key=lambda e: e["episode_index"])
        files.write_index(self.root, self.index)
        return joined

    def begin_episode(self, **meta: Any) -> EpisodeRecorder:
        return EpisodeRecorder(self, self.next_episode_index, meta)

    def close(self) -> None:
        self._stack.close()

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class EpisodeRecorder:
    """One episode being recorded: rows go to the journal and to memory; ``save`` joins it."""

    def __init__(self, writer: DatasetWriter, episode_index: int, meta: Mapping[str, Any]) -> None:
        self.writer = writer
        self.episode_index = episode_index
        self.columns = writer.quality.columns + list(writer.layout.names)
        self.n_quality = len(writer.quality.columns)
        self.meta = {
            "episode_index": episode_index,
            "start_wall_time": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds"),
            "software_version": software_version(),
            "calibration_hash": writer.calibration_hash,
            **dict(meta),
        }
        self._chunks: list[np.ndarray] = []
        self.n_rows = 0
        self.stats: dict[str, Any] = {}
        self.journal = JournalWriter(
            files.journal_file(writer.root, episode_index),
            {
                "columns": self.columns,
                "layout": writer.layout.to_json(),
                "quality": writer.quality.to_json(),
                "fps": writer.fps,
                "episode": self.meta,
            },
        )

    def add(self, features: np.ndarray, quality: Mapping[str, Any]) -> None:
        """Append ``n`` rows: ``features`` (n, F) in layout order, ``quality`` column -> (n,) values.

        ``frame_index`` and ``timestamp`` are required; ``flags`` defaults to
        ``FLAG_MISSING`` where a row has a NaN; other quality columns default to NaN/0.
        """
        rows = quality_rows(self.writer.layout, self.writer.quality, features, quality)
        n = len(rows)
        self.journal.append_rows(rows)
        self._chunks.append(rows)
        self.n_rows += n

    def update_stats(self, stats: Mapping[str, Any]) -> None:
        """Record the latest counters (journaled, so a recovered episode keeps them)."""
        self.stats = dict(stats)
        self.journal.append_stats(self.stats)

    def rows(self) -> np.ndarray:
        return np.concatenate(self._chunks) if self._chunks else np.empty((0, len(self.columns)))

    def save(
        self, *, complete: bool = True, end_reason: str = "completed", stats: Mapping[str, Any] | None = None
    ) -> dict[str, Any]:
        """Join the episode to the dataset (atomically) and remove its journal."""
        if stats is not None:
            self.stats = dict(stats)
        self.journal.close()
        rows = self.rows()
        check_frame_index(rows[:, 0], self.journal.path)
        table = rows_to_table(rows, self.writer.layout, self.writer.quality)
        entry = {
            "drops": 0,
            "overruns": 0,
            "crc_errors": 0,
            **self.meta,
            **self.stats,
            "complete": bool(complete),
            "end_reason": end_reason,
        }
        entry = join_episode(self.writer.root, table, entry, self.writer.index)
        os.unlink(self.journal.path)
        return entry


def quality_rows(
    layout: FeatureLayout, quality_spec: QualitySpec, features: np.ndarray, quality: Mapping[str, Any]
) -> np.ndarray:
    """Rows (n, Q+F) -- quality columns, then features -- from ``features`` (n, F) in layout order and
    ``quality`` column -> (n,) values. ``frame_index`` and ``timestamp`` are required; ``flags`` defaults
    to ``FLAG_MISSING`` where a row has a NaN; other quality columns default to NaN/0."""
    features = np.atleast_2d(np.asarray(features, dtype=np.float64))
    n, f = features.shape
    if f != layout.n_features:
        raise ValueError(f"features must have {layout.n_features} columns, got {f}")
    unknown = set(quality) - set(quality_spec.columns)
    if unknown:
        raise ValueError(f"unknown quality columns: {sorted(unknown)}")
    rows = np.empty((n, len(quality_spec.columns) + f))
    for j, name in enumerate(quality_spec.columns):
        if name in quality:
            rows[:, j] = np.broadcast_to(np.asarray(quality[name], dtype=np.float64), (n,))
        elif name in ("frame_index", "timestamp"):
            raise ValueError(f"quality column {name!r} is required")
        elif name == "flags":
            rows[:, j] = missing_flags(features)
        else:
            rows[:, j] = np.nan
    rows[:, len(quality_spec.columns) :] = features
    return rows


def check_frame_index(frame_index: np.ndarray, where: Path | str) -> None:
    if len(frame_index) and not np.array_equal(frame_index, np.arange(len(frame_index))):
        raise ValueError(f"{where}: frame_index must run 0..n-1 without gaps")


def write_dataset(
    root: str | Path,
    episodes: Sequence[np.ndarray],
    feature_names: Sequence[str],
    units: Mapping[str, str],
    fps: float,
    labels: Sequence[Mapping[str, Any]],
    source: str = "synthetic",
    groups: Mapping[str, Any] | None = None,
    packed: bool = False,
) -> Path:
    """Write already-complete arrays (synthetic or imported) as a dataset that passes ``check``.

    ``episodes[i]`` is (T_i, F) in ``feature_names`` order, NaN where missing;
    ``labels[i]`` is the episode's metadata (scenario, behaviour, ...). Quality
    columns are ``frame_index``, ``timestamp = frame_index / fps`` and ``flags``.
    """
    if len(episodes) != len(labels):
        raise ValueError(f"{len(episodes)} episodes but {len(labels)} label dicts")
    layout = FeatureLayout(
        names=tuple(feature_names), units=units, groups=groups if groups is not None else _groups_for(feature_names)
    )
    quality = QualitySpec()
    with DatasetWriter(root, layout=layout, fps=fps, quality=quality, source=source) as writer:
        if packed:
            writer.add_complete_episodes(episodes, [{"source": source, **dict(m)} for m in labels], end_reason=source)
            return Path(root)
        for data, meta in zip(episodes, labels):
            data = np.asarray(data, dtype=np.float64)
            if data.ndim != 2 or data.shape[1] != layout.n_features:
                raise ValueError(f"each episode must be (T, {layout.n_features}), got {data.shape}")
            rec = writer.begin_episode(source=source, **dict(meta))
            t = np.arange(len(data))
            rec.add(data, {"frame_index": t, "timestamp": t / float(fps)})
            rec.save(complete=True, end_reason=source)
    return Path(root)


def _groups_for(feature_names: Sequence[str]) -> Mapping[str, Any]:
    from psg.dataset.features import default_groups

    try:
        return default_groups(feature_names)
    except ValueError as e:
        raise DatasetFormatError("<write_dataset>", "groups", str(e)) from None
