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
        problems.append(Problem("meta/episodes.jsonl", f"episode_index must run 0..{len(numbers) - 1} without gaps or repeats, got {_short(numbers)}"))

    expected = {c: quality.arrow_type(c) for c in quality.columns} | {n: pa.float64() for n in layout.names}
    for entry in index:
        problems += _check_episode(root, entry, expected, layout.names)

    indexed = {e["file"] for e in index}
    for p in sorted((root / "data").glob("*.parquet")) if (root / "data").is_dir() else []:
        if _rel(root, p) not in indexed:
            problems.append(Problem(_rel(root, p), "not in meta/episodes.jsonl (an interrupted join? run `python -m psg.dataset recover`)"))
    for j in sorted((root / "journal").glob("*.psgj")) if (root / "journal").is_dir() else []:
        problems.append(Problem(_rel(root, j), "unrecovered journal of a crashed recording; run `python -m psg.dataset recover DIR`"))
    return problems


def _check_episode(root: Path, entry: dict, expected: dict[str, pa.DataType], features: tuple[str, ...]) -> list[Problem]:
    rel = str(entry["file"])
    path = root / rel
    if not path.is_file():
        return [Problem(rel, "missing (listed in meta/episodes.jsonl)")]
    out = []
    if files.sha256_file(path) != entry["sha256"]:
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
    if table.num_rows != entry["sample_count"]:
        out.append(Problem(rel, f"{table.num_rows} rows but sample_count {entry['sample_count']} in meta/episodes.jsonl"))
    fi = table.column("frame_index").to_numpy()
    if not np.array_equal(fi, np.arange(len(fi))):
        first = int(np.nonzero(fi != np.arange(len(fi)))[0][0])
        out.append(Problem(rel, f"frame_index not contiguous from 0: row {first} has {int(fi[first])}"))
    nan_rows = np.zeros(table.num_rows, dtype=bool)
    for n in features:
        nan_rows |= np.isnan(table.column(n).to_numpy(zero_copy_only=False))
    flags = table.column("flags").to_numpy()
    unflagged = nan_rows & ((flags & FLAG_MISSING) == 0)
    if unflagged.any():
        out.append(Problem(rel, f"{int(unflagged.sum())} rows have missing values without the 'missing' flag (first: row {int(np.argmax(unflagged))})"))
    return out


def _rel(root: Path, p: str | Path) -> str:
    try:
        return str(Path(p).relative_to(root))
    except ValueError:
        return str(p)


def _short(xs: list) -> str:
    return str(xs if len(xs) <= 8 else xs[:4] + ["..."] + xs[-3:])
