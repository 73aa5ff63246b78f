"""``import_recordings``: external recordings + a map -> a psg dataset, all or nothing.

Every file is read and mapped before anything is written, so a bad map or file leaves
no output. The dataset is then written with :func:`psg.dataset.write_dataset` (one
episode per file, quality columns ``frame_index``/``timestamp``/``flags``) into a
temporary sibling directory that is renamed onto ``out`` only when complete.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .. import files
from ..errors import DatasetExistsError
from ..recorder import write_dataset
from .errors import MapError
from .extract import Extracted, extract
from .mapfile import ImportMap, load_map
from .readers import reader_for

FIRST_LABELS = ("scenario", "behaviour")  # listed first in groups.labels when present


@dataclass
class ImportedFile:
    path: Path
    format: str  # "csv", "parquet", "npy", "npz", "mat-v5", "mat-v7.3", "hdf5"
    samples: int
    labels: dict[str, Any]


@dataclass
class ImportResult:
    root: Path | None  # the dataset written, None for a dry run
    fps: float
    names: list[str]
    units: dict[str, str]
    groups: dict[str, Any]  # inputs, targets (sub-groups), labels
    files: list[ImportedFile] = field(default_factory=list)

    def summary(self) -> str:
        sizes = [f"inputs {len(self.groups['inputs'])}"] + [
            f"targets.{k} {len(v)}" for k, v in self.groups["targets"].items()
        ]
        labels = ", ".join(self.groups["labels"]) or "none"
        total = sum(f.samples for f in self.files)
        return f"{len(self.files)} files, {total} samples at {self.fps:g} Hz, {len(self.names)} features ({', '.join(sizes)}), labels: {labels}"


def import_recordings(
    paths: Sequence[str | Path], map_: ImportMap | str | Path, out: str | Path, *, dry_run: bool = False
) -> ImportResult:
    """Import ``paths`` (one episode each, in this order) with ``map_`` into a new dataset ``out``."""
    m = map_ if isinstance(map_, ImportMap) else load_map(map_)
    out = Path(out)
    if not paths:
        raise ValueError("no recordings to import")
    if not dry_run:
        _check_out(out)
    recordings = [Path(p) for p in paths]
    # Cheap checks of every file first (exists, readable format, a [[file]] rule), then the reading.
    plan = [(p, reader_for(p), m.rule_for(p)) for p in recordings]
    mapped: list[tuple[Extracted, ImportedFile, dict[str, Any]]] = []  # (features, summary, provenance)
    for p, read, rule in plan:
        rec = read(p)
        ex = extract(m, rec)
        labels = dict(rule.labels) if rule else {}
        for k in ex.labels:
            if k in labels:
                raise MapError(
                    m.path,
                    f"{rule.key}.{k}" if rule else k,
                    f"label {k!r} of {p.name} is given by both [[file]] and a label feature",
                )
        labels.update(ex.labels)
        provenance = {"source_file": p.name, "source_format": rec.format, "source_sha256": rec.sha256()}
        mapped.append((ex, ImportedFile(p, rec.format, len(ex.data), labels), provenance))
    first_ex, first_file, _ = mapped[0]
    for ex, f, _ in mapped[1:]:
        _same_layout(m, first_ex, first_file, ex, f)
    label_keys = _label_keys(m, [f for _, f, _ in mapped])
    groups = {**first_ex.groups, "labels": label_keys}
    result = ImportResult(None, m.fps, first_ex.names, first_ex.units, groups, [f for _, f, _ in mapped])
    if dry_run:
        return result
    result.root = _write(m, out, mapped, groups)
    return result


def _check_out(out: Path) -> None:
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise DatasetExistsError(f"{out} exists and is not empty; import writes a new dataset")


def _same_layout(m: ImportMap, a: Extracted, fa: ImportedFile, b: Extracted, fb: ImportedFile) -> None:
    """Every file must give the same features: a different array shape would change the columns."""
    if a.names == b.names:
        return
    diff = next((i for i, (x, y) in enumerate(zip(a.names, b.names)) if x != y), min(len(a.names), len(b.names)))
    name = b.names[diff] if diff < len(b.names) else a.names[diff]
    key = b.producer.get(name) or a.producer.get(name) or "feature"
    raise MapError(
        m.path,
        f"{key}.source",
        f"{fb.path.name} maps to {len(b.names)} features but {fa.path.name} to {len(a.names)} (first difference at column {diff}, {name!r}): "
        "every file must hold its variables in the same shapes",
    )


def _label_keys(m: ImportMap, imported: list[ImportedFile]) -> list[str]:
    keys = list(imported[0].labels)
    for f in imported[1:]:
        if set(f.labels) != set(keys):
            raise MapError(
                m.path,
                "file",
                f"{f.path.name} has labels {sorted(f.labels)} but {imported[0].path.name} has {sorted(keys)}: every file needs the same label keys",
            )
    return [k for k in FIRST_LABELS if k in keys] + [k for k in keys if k not in FIRST_LABELS]


def _write(
    m: ImportMap, out: Path, mapped: list[tuple[Extracted, ImportedFile, dict[str, Any]]], groups: dict[str, Any]
) -> Path:
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.importing-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)  # left by an earlier crash of this same pid: never a dataset
    first = mapped[0][0]
    try:
        write_dataset(
            tmp,
            [np.asarray(ex.data) for ex, _, _ in mapped],
            first.names,
            first.units,
            m.fps,
            [{**f.labels, **prov} for _, f, prov in mapped],
            source="import",
            groups=groups,
        )
        info = files.read_info(tmp)
        info["import"] = {
            "map_file": Path(m.path).name,
            "map_sha256": _sha256_or_none(m.path),
            "robot": m.robot,
            "on_nan": m.on_nan,
        }
        files.write_info(tmp, info)
        os.replace(tmp, out)  # an empty ``out`` directory is replaced as well
        files.fsync_dir(out.parent)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _sha256_or_none(path: str) -> str | None:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None
