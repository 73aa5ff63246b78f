"""On-disk layout of a psg dataset, atomic writes, and the two metadata files.

::

    DIR/meta/info.json          fps, features (names, units, dtypes, groups), quality columns
    DIR/meta/episodes.jsonl     one JSON object per joined episode, in episode order
    DIR/meta/.lock              flock held by the one process writing the dataset
    DIR/data/episode_000000.parquet          one recorded episode
    DIR/data/packed_000000-001999.parquet    episodes 0..1999 written at once (synthetic, imported):
                                             each index entry's rows are row_offset .. + sample_count
    DIR/journal/episode_000001.psgj   while an episode is being recorded (or after a crash)
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
from pathlib import Path
from typing import Any, Iterator

from .errors import DatasetFormatError, DatasetLockedError

FORMAT_NAME = "psg-episodes"  # info.json "format": tells a psg dataset from other directories
FORMAT_VERSION = 1  # bump when the on-disk layout changes incompatibly


def info_path(root: Path) -> Path:
    return Path(root) / "meta" / "info.json"


def index_path(root: Path) -> Path:
    return Path(root) / "meta" / "episodes.jsonl"


def episode_file(index: int) -> str:
    """Path of an episode's Parquet file, relative to the dataset root."""
    return f"data/episode_{index:06d}.parquet"


def packed_file(first: int, last: int) -> str:
    """Path of a Parquet file holding episodes ``first..last`` (inclusive), relative to the dataset root."""
    return f"data/packed_{first:06d}-{last:06d}.parquet"


def journal_file(root: Path, index: int) -> Path:
    return Path(root) / "journal" / f"episode_{index:06d}.psgj"


def fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``path`` so that a crash leaves either the old or the new content: temp, fsync, rename."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    fsync_dir(path.parent)


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def write_info(root: Path, info: dict[str, Any]) -> None:
    atomic_write_bytes(info_path(root), (json.dumps(info, indent=2) + "\n").encode())


def read_info(root: Path) -> dict[str, Any]:
    """Parse meta/info.json and check the fields every reader relies on."""
    path = info_path(root)
    if not path.is_file():
        raise DatasetFormatError(path, None, "missing: not a psg dataset directory")
    try:
        info = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DatasetFormatError(path, None, f"not valid JSON ({e})") from None
    if not isinstance(info, dict):
        raise DatasetFormatError(path, None, "top level must be a JSON object")
    for key, kind in [("fps", (int, float)), ("feature_names", list), ("units", dict), ("quality", dict)]:
        if key not in info:
            raise DatasetFormatError(path, key, "missing")
        if not isinstance(info[key], kind) or isinstance(info[key], bool):
            raise DatasetFormatError(path, key, f"must be {kind}")
    if not info["fps"] > 0:
        raise DatasetFormatError(path, "fps", f"must be > 0, got {info['fps']}")
    if info.get("format", FORMAT_NAME) != FORMAT_NAME:
        raise DatasetFormatError(path, "format", f"expected {FORMAT_NAME!r}, got {info.get('format')!r}")
    return info


def write_index(root: Path, entries: list[dict[str, Any]]) -> None:
    """Rewrite meta/episodes.jsonl atomically (the index is small; a torn append is impossible)."""
    text = "".join(json.dumps(e, sort_keys=True) + "\n" for e in entries)
    atomic_write_bytes(index_path(root), text.encode())


INDEX_REQUIRED = ("episode_index", "file", "sample_count", "sha256", "complete")


def read_index(root: Path) -> list[dict[str, Any]]:
    path = index_path(root)
    if not path.is_file():
        raise DatasetFormatError(path, None, "missing")
    entries = []
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            e = json.loads(line)
        except json.JSONDecodeError as err:
            raise DatasetFormatError(path, None, f"line {lineno} is not valid JSON ({err})") from None
        if not isinstance(e, dict):
            raise DatasetFormatError(path, None, f"line {lineno} must be a JSON object")
        for key in INDEX_REQUIRED:
            if key not in e:
                raise DatasetFormatError(path, key, f"missing on line {lineno}")
        entries.append(e)
    return entries


@contextlib.contextmanager
def dataset_lock(root: Path) -> Iterator[None]:
    """Hold the dataset's writer lock; the kernel drops it if the process dies (kill -9 included)."""
    lock = Path(root) / "meta" / ".lock"
    lock.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise DatasetLockedError(f"{root}: another process is writing this dataset") from None
        yield
    finally:
        os.close(fd)  # closing releases the flock
