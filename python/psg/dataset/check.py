"""``check``: validate a dataset directory and list every problem found, each naming its file."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from psg.dataset.features import FeatureLayout, LayoutError

from . import files
from .errors import DatasetFormatError
from .schema import FLAG_MISSING, QualitySpec


@dataclass(frozen=True)
class Problem:
    path: str  # the file at fault, relative to the dataset root where possible
    message: str

    def __str__(self) -> str:
        return f"{self.path}: {self.message}"


def check(root: str | Path) -> list[Problem]:
    """All problems of the dataset at ``root``; an empty list means it is valid."""
    root = Path(root)
    try:
        info = files.read_info(root)
        layout = FeatureLayout.from_json(info)
        quality = QualitySpec.from_json(info["quality"])
        index = files.read_index(root)
    except DatasetFormatError as e:
        return [Problem(_rel(root, e.path), str(e).split(": ", 1)[-1])]
    except (LayoutError, KeyError, TypeError) as e:
        return [Problem("meta/info.json", f"invalid feature layout: {e}")]
    problems: list[Problem] = []
    if info["quality"].get("columns") != quality.columns:
        problems.append(Problem("meta/info.json", "field 'quality.columns' does not match the quality spec"))

    numbers = [e["episode_index"] for e in index]
    if numbers != list(range(len(numbers))):
        problems.append(
            Problem(
                "meta/episodes.jsonl",
                f"episode_index must run 0..{len(numbers) - 1} without gaps or repeats, got {_short(numbers)}",
            )
        )

    expected = {c: quality.arrow_type(c) for c in quality.columns} | {n: pa.float64() for n in layout.names}
    by_file: dict[str, list[dict]] = {}
    for entry in index:
        by_file.setdefault(str(entry["file"]), []).append(entry)
    for entries in by_file.values():
        problems += _check_file(root, entries, expected, layout.names)

    indexed = {e["file"] for e in index}
    for p in sorted((root / "data").glob("*.parquet")) if (root / "data").is_dir() else []:
        if _rel(root, p) not in indexed:
            problems.append(
                Problem(
                    _rel(root, p),
                    "not in meta/episodes.jsonl (an interrupted join? run `python -m psg.dataset recover`)",
                )
            )
    for j in sorted((root / "journal").glob("*.psgj")) if (root / "journal").is_dir() else []:
        problems.append(
            Problem(
                _rel(root, j), "unrecovered journal of a crashed recording; run `python -m psg.dataset recover DIR`"
            )
        )
    return problems


def _check_file(
    root: Path, entries: list[dict], expected: dict[str, pa.DataType], features: tuple[str, ...]
) -> list[Problem]:
    """One Parquet file and the index entries of the episode(s) it holds (several when packed)."""
    rel = str(entries[0]["file"])
    path = root / rel
    if not path.is_file():
        return [Problem(rel, "missing (listed in meta/episodes.jsonl)")]
    out = []
    digest = files.sha256_file(path)
    if any(e["sha256"] != digest for e in entries):
        out.append(Problem(rel, "sha256 does not match meta/episodes.jsonl (file changed or corrupted)"))
    try:
        table = pq.read_table(path, page_checksum_verification=True)
    except (OSError, pa.ArrowException) as e:
        return out + [Problem(rel, f"unreadable Parquet: {e}")]
    for name, typ in expected.items():
        if name not in table.column_names:
            out.append(Problem(rel, f"column {name!r} missing"))
        elif table.schema.field(name).type != typ:
            out.append(Problem(rel, f"column {name!r} is {table.schema.field(name).type}, expected {typ}"))
    if out:
        return out
    packed = any("row_offset" in e for e in entries)
    if not packed and len(entries) > 1:
        return [Problem(rel, f"listed by {len(entries)} episodes in meta/episodes.jsonl without row_offset")]
    spans = [(int(e.get("row_offset", 0)), int(e["sample_count"]), e["episode_index"]) for e in entries]
    total = sum(n for _, n, _ in spans)
    if table.num_rows != total:
        what = f"sample_count {total}" if not packed else f"{total} rows in all for its {len(entries)} episodes"
        out.append(Problem(rel, f"{table.num_rows} rows but {what} in meta/episodes.jsonl"))
        return out
    fi = table.column("frame_index").to_numpy()
    expected_offset = 0
    for lo, n, ep in sorted(spans):
        if lo != expected_offset:
            out.append(
                Problem(rel, f"episode {ep}: row_offset {lo}, expected {expected_offset} (rows overlap or leave a gap)")
            )
            return out
        expected_offset += n
        part = fi[lo : lo + n]
        if not np.array_equal(part, np.arange(n)):
            first = int(np.nonzero(part != np.arange(n))[0][0])
            where = f"episode {ep}: " if packed else ""
            out.append(
                Problem(rel, f"{where}frame_index not contiguous from 0: row {lo + first} has {int(part[first])}")
            )
    nan_rows = np.zeros(table.num_rows, dtype=bool)
    for n in features:
        nan_rows |= np.isnan(table.column(n).to_numpy(zero_copy_only=False))
    flags = table.column("flags").to_numpy()
    unflagged = nan_rows & ((flags & FLAG_MISSING) == 0)
    if unflagged.any():
        out.append(
            Problem(
                rel,
                f"{int(unflagged.sum())} rows have missing values without the 'missing' flag (first: row {int(np.argmax(unflagged))})",
            )
        )
    return out


def _rel(root: Path, p: str | Path) -> str:
    try:
        return str(Path(p).relative_to(root))
    except ValueError:
        return str(p)


def _short(xs: list) -> str:
    return str(xs if len(xs) <= 8 else xs[:4] + ["..."] + xs[-3:])
