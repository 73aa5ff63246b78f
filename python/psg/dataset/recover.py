"""Turn the journals a crash left behind into episodes marked incomplete.

Cases, by where the recorder died (see :mod:`psg.dataset.recorder`):

1. before the Parquet rename: the journal is the truth; its good records become an
   episode with ``complete: false, end_reason: "recovered"``;
2. after the rename, before the index: the Parquet file is whole (it was fsynced and
   carries its index entry in its metadata), so it is indexed as it was;
3. after the index, before the journal was removed: the journal is just removed.

Leftover ``.tmp`` files are removed in every case.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from psg.dataset.features import FeatureLayout

from . import files
from .join import EPISODE_META_KEY, join_episode
from .journal import read_journal
from .schema import QualitySpec, rows_to_table


@dataclass
class Recovered:
    episode_index: int
    action: str  # "journal" (rebuilt from the journal), "indexed" (orphan file indexed), "cleaned"
    samples: int
    discarded_bytes: int = 0
    problem: str | None = None


def recover(root: str | Path) -> list[Recovered]:
    """Recover every journal in ``root`` (takes the dataset lock)."""
    root = Path(root)
    files.read_info(root)  # a clear error if this is not a dataset
    with files.dataset_lock(root):
        return recover_locked(root)


def recover_locked(root: Path) -> list[Recovered]:
    """As :func:`recover`, for a caller that already holds the lock."""
    index = files.read_index(root)
    indexed = {e["episode_index"] for e in index}
    done: list[Recovered] = []
    for tmp in list((root / "data").glob(".*.tmp")) + list((root / "meta").glob(".*.tmp")):
        tmp.unlink()
    journals = sorted((root / "journal").glob("episode_*.psgj")) if (root / "journal").is_dir() else []
    for jpath in journals:
        ep = int(jpath.stem.split("_")[1])
        final = root / files.episode_file(ep)
        if ep in indexed:
            done.append(Recovered(ep, "cleaned", 0))
        elif final.exists() and _orphan_entry(final) is not None:
            entry = _orphan_entry(final)
            table = pq.read_table(final)
            join_episode(root, table, entry, index)
            done.append(Recovered(ep, "indexed", table.num_rows))
        else:
            contents = read_journal(jpath)
            meta = contents.meta
            layout = FeatureLayout.from_json(meta["layout"])
            quality = QualitySpec.from_json(meta["quality"])
            rows = _contiguous_prefix(contents.rows)
            table = rows_to_table(rows, layout, quality)
            entry = {
                "drops": 0,
                "overruns": 0,
                "crc_errors": 0,
                **meta["episode"],
                **contents.stats,
                "complete": False,
                "end_reason": "recovered",
                "recovery": {"discarded_bytes": contents.discarded_bytes, "problem": contents.problem},
            }
            join_episode(root, table, entry, index)
            done.append(Recovered(ep, "journal", len(rows), contents.discarded_bytes, contents.problem))
        jpath.unlink()
        indexed.add(ep)
    if journals:
        files.fsync_dir(root / "journal")
    return done


def _orphan_entry(path: Path) -> dict | None:
    """The index entry stored in a whole Parquet file's metadata, or None if unreadable."""
    try:
        md = pq.read_schema(path).metadata or {}
        return json.loads(md[EPISODE_META_KEY]) if EPISODE_META_KEY in md else None
    except (OSError, ValueError, KeyError):
        return None


def _contiguous_prefix(rows: np.ndarray) -> np.ndarray:
    """Rows up to the first break in frame_index (the journal is append-only, so none is expected)."""
    fi = rows[:, 0]
    bad = np.nonzero(fi != np.arange(len(fi)))[0]
    return rows[: bad[0]] if len(bad) else rows
