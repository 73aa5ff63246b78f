"""Append-only episode journal: what survives a kill -9 or a power cut mid-recording.

File layout::

    b"PSGJRNL1\\n"                                   magic
    record*                                          until the end of the file

    record = tag (4 bytes) | length u32 LE | crc32 u32 LE | payload (length bytes)

``crc32`` (zlib) covers tag and payload. Tags:

- ``META``: JSON, written once first: column names, layout, quality spec, fps, episode meta.
- ``ROWS``: ``u32 n`` then ``n * n_columns`` float64 LE, row-major (quality columns, features).
- ``STAT``: JSON with the latest counters (drops, overruns, CRC errors, ...); the last one wins.

Every record goes to the kernel with one ``os.write`` as it is appended, so a killed
process loses nothing it appended; ``fsync`` runs at least every ``fsync_interval_s``
(default 0.5 s), so a power cut loses under a second. A reader stops at the first
truncated or corrupt record and reports how many bytes it discarded.
"""

from __future__ import annotations

import json
import os
import struct
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from psg import PsgError

MAGIC = b"PSGJRNL1\n"
_HEAD = struct.Struct("<4sII")  # tag, payload length, crc32
TAG_META, TAG_ROWS, TAG_STAT = b"META", b"ROWS", b"STAT"
MAX_RECORD = 256 << 20  # a length above this is corruption, not data


class JournalError(PsgError):
    """The journal cannot be used at all (no magic, no META record)."""


class JournalWriter:
    """Append records to a new journal file. One writer per file."""

    def __init__(self, path: Path, meta: dict[str, Any], *, fsync_interval_s: float = 0.5) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.n_columns = len(meta["columns"])
        self._fsync_interval = fsync_interval_s
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_APPEND, 0o644)
        os.write(self._fd, MAGIC)
        self._append(TAG_META, json.dumps(meta).encode())
        self._sync()

    def _append(self, tag: bytes, payload: bytes) -> None:
        crc = zlib.crc32(payload, zlib.crc32(tag))
        os.write(self._fd, _HEAD.pack(tag, len(payload), crc) + payload)

    def _sync(self) -> None:
        os.fsync(self._fd)
        self._last_sync = time.monotonic()

    def append_rows(self, rows: np.ndarray) -> None:
        rows = np.ascontiguousarray(rows, dtype="<f8")
        if rows.ndim != 2 or rows.shape[1] != self.n_columns:
            raise ValueError(f"journal rows must be (n, {self.n_columns}), got {rows.shape}")
        if len(rows):
            self._append(TAG_ROWS, struct.pack("<I", len(rows)) + rows.tobytes())
        self.maybe_sync()

    def append_stats(self, stats: dict[str, Any]) -> None:
        self._append(TAG_STAT, json.dumps(stats).encode())
        self.maybe_sync()

    def maybe_sync(self) -> None:
        """fsync when the last one is older than the interval (call it at least once a second)."""
        if time.monotonic() - self._last_sync >= self._fsync_interval:
            self._sync()

    def close(self) -> None:
        if self._fd >= 0:
            self._sync()
            os.close(self._fd)
            self._fd = -1


@dataclass
class JournalContents:
    """What a journal held up to its first bad record."""

    meta: dict[str, Any]
    rows: np.ndarray  # (n, n_columns) float64
    stats: dict[str, Any] = field(default_factory=dict)
    records: int = 0  # good records read, META included
    discarded_bytes: int = 0  # bytes after the last good record (a torn tail or corruption)
    problem: str | None = None  # why reading stopped early, None when the file ended cleanly


def read_journal(path: Path) -> JournalContents:
    data = Path(path).read_bytes()
    if not data.startswith(MAGIC):
        raise JournalError(f"{path}: not a psg journal (bad magic)")
    pos = len(MAGIC)
    meta: dict[str, Any] | None = None
    chunks: list[np.ndarray] = []
    stats: dict[str, Any] = {}
    records = 0
    problem = None
    while pos < len(data):
        if pos + _HEAD.size > len(data):
            problem = "truncated record header"
            break
        tag, length, crc = _HEAD.unpack_from(data, pos)
        if length > MAX_RECORD or pos + _HEAD.size + length > len(data):
            problem = f"truncated record at byte {pos}"
            break
        payload = data[pos + _HEAD.size : pos + _HEAD.size + length]
        if zlib.crc32(payload, zlib.crc32(tag)) != crc:
            problem = f"checksum mismatch at byte {pos}"
            break
        if tag == TAG_META:
            meta = json.loads(payload)
        elif meta is None:
            problem = "record before META"
            break
        elif tag == TAG_ROWS:
            (n,) = struct.unpack_from("<I", payload)
            ncol = len(meta["columns"])
            if len(payload) != 4 + 8 * n * ncol:
                problem = f"ROWS record of wrong size at byte {pos}"
                break
            chunks.append(np.frombuffer(payload, dtype="<f8", offset=4).reshape(n, ncol))
        elif tag == TAG_STAT:
            stats = json.loads(payload)
        else:
            problem = f"unknown record tag {tag!r} at byte {pos}"
            break
        records += 1
        pos += _HEAD.size + length
    if meta is None:
        raise JournalError(f"{path}: no readable META record ({problem or 'empty'})")
    ncol = len(meta["columns"])
    rows = np.concatenate(chunks) if chunks else np.empty((0, ncol))
    return JournalContents(meta, rows, stats, records, len(data) - pos, problem)
