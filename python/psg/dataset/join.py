"""Joining a finished episode into the dataset: the one atomic write that both the recorder and
crash recovery use (so neither imports the other)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from . import files

EPISODE_META_KEY = b"psg.episode"  # Parquet schema metadata: the episode's index entry, sans sha256


def join_episode(root: Path, table: pa.Table, entry: dict[str, Any], index: list[dict[str, Any]]) -> dict[str, Any]:
    """Write ``table`` as episode ``entry['episode_index']`` and add ``entry`` to ``index``, atomically."""
    root = Path(root)
    rel = files.episode_file(entry["episode_index"])
    entry = {**entry, "file": rel, "sample_count": table.num_rows}
    table = table.replace_schema_metadata({EPISODE_META_KEY: json.dumps(entry, sort_keys=True).encode()})
    final = root / rel
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.with_name(f".{final.name}.tmp")
    pq.write_table(table, tmp, compression="zstd", write_page_checksum=True)
    with open(tmp, "rb+") as f:
        os.fsync(f.fileno())
    entry["sha256"] = files.sha256_file(tmp)
    os.replace(tmp, final)
    files.fsync_dir(final.parent)
    new_index = [e for e in index if e["episode_index"] != entry["episode_index"]] + [entry]
    new_index.sort(key=lambda e: e["episode_index"])
    files.write_index(root, new_index)
    index[:] = new_index
    return entry
