"""Fitting a map to one recording: select, expand and scale each feature into a (T, F) array.

Every mismatch between the map and the file (unknown variable, index out of range,
mixed lengths, NaN, a label that varies) is a ``MapError`` naming the map key and
listing the variables the file really has, with their shapes.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .mapfile import PLACEHOLDERS, FeatureSpec, ImportMap
from .readers import Recording


@dataclass
class Extracted:
    """One recording, mapped: the features in map order, their groups, and the labels read from it."""

    names: list[str]  # feature names, in column order
    units: dict[str, str]  # name -> unit
    groups: dict[str, Any]  # {"inputs": [...], "targets": {sub: [...]}} (labels are added per dataset)
    data: np.ndarray  # (T, F) float64
    labels: dict[str, Any] = field(default_factory=dict)  # label features: name -> value
    producer: dict[str, str] = field(default_factory=dict)  # feature name -> the map key that made it


def extract(m: ImportMap, rec: Recording) -> Extracted:
    out = Extracted([], {}, {"inputs": [], "targets": {}}, np.empty((0, 0)))
    columns: list[np.ndarray] = []
    first: tuple[FeatureSpec, int] | None = None  # the first measured feature and its length
    for spec in m.features:
        values = _select(m, spec, rec)  # (N, ...) after sample_axis and index
        if spec.is_label:
            out.labels[spec.name] = _label_value(m, spec, rec, values)
            continue
        if values.dtype.kind not in "biuf":
            raise spec.error(
                m.path,
                "source",
                f"{spec.source!r} in {rec.path.name} holds text, not numbers (a text variable can only be a label)",
                rec.describe(),
            )
        n = values.shape[0]
        if n == 0:
            raise spec.error(m.path, "source", f"{spec.source!r} in {rec.path.name} has no samples", rec.describe())
        if first is None:
            first = (spec, n)
        elif n != first[1]:
            raise spec.error(
                m.path,
                "source",
                f"mixed lengths in {rec.path.name}: {spec.source!r} has {n} samples but {first[0].source!r} has {first[1]}; every feature of a file needs one value per sample",
                rec.describe(),
            )
        names, cols = _expand(m, spec, rec, values)
        cols = _check_values(m, spec, rec, cols.astype(np.float64)) * spec.scale + spec.offset
        for name in names:
            if name in out.producer:
                raise spec.error(
                    m.path, "name", f"produces feature {name!r}, which {out.producer[name]} already produces"
                )
            out.producer[name] = spec.key
            out.units[name] = spec.unit
        out.names += names
        if spec.group == "inputs":
            out.groups["inputs"] += names
        else:
            out.groups["targets"].setdefault(spec.group.split(".", 1)[1], []).extend(names)
        columns.append(cols)
    out.data = np.concatenate(columns, axis=1)
    return out


def _select(m: ImportMap, spec: FeatureSpec, rec: Recording) -> np.ndarray:
    """The variable with the sample axis first and ``index`` applied to the per-sample axes."""
    if spec.source not in rec.variables:
        if spec.source in rec.skipped:
            msg = f"variable {spec.source!r} in {rec.path.name} cannot be imported: {rec.skipped[spec.source]}"
        else:
            close = difflib.get_close_matches(spec.source, list(rec.variables), n=1)
            msg = f"unknown variable {spec.source!r} in {rec.path.name}" + (
                f" (did you mean {close[0]!r}?)" if close else ""
            )
        raise spec.error(m.path, "source", msg, rec.describe())
    arr = rec.variables[spec.source]
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if not -arr.ndim <= spec.sample_axis < arr.ndim:
        raise spec.error(
            m.path, "sample_axis", f"{spec.source!r} has shape {arr.shape}: no axis {spec.sample_axis}", rec.describe()
        )
    arr = np.moveaxis(arr, spec.sample_axis, 0)
    per_sample = arr.shape[1:]
    if len(spec.index) > len(per_sample):
        raise spec.error(
            m.path,
            "index",
            f"index {list(spec.index)} has {len(spec.index)} entries but {spec.source!r} {arr.shape} has {len(per_sample)} axes after the sample axis",
            rec.describe(),
        )
    for axis, (i, size) in enumerate(zip(spec.index, per_sample), 1):
        if not -size <= i < size:
            raise spec.error(
                m.path,
                "index",
                f"index {list(spec.index)} is out of range for {spec.source!r} with shape {arr.shape}: axis {axis} has {size} entries (0-based)",
                rec.describe(),
            )
    return arr[(slice(None), *spec.index)]


def _expand(m: ImportMap, spec: FeatureSpec, rec: Recording, values: np.ndarray) -> tuple[list[str], np.ndarray]:
    """Feature names and their (N, k) columns: one, or one per position of the remaining axes."""
    rest = values.shape[1:]
    n = values.shape[0]
    where = spec.source + (str(list(spec.index)) if spec.index else "")
    holes = spec.placeholders
    if not holes:
        if int(np.prod(rest)) != 1:
            hint = ", ".join("{" + p + "}" for p in PLACEHOLDERS[: len(rest)])
            raise spec.error(
                m.path,
                "index",
                f"{where} has {int(np.prod(rest))} values per sample (shape {values.shape}), not one: give an index, or put {hint} in the name to expand it",
                rec.describe(),
            )
        return [spec.name], values.reshape(n, 1)
    if len(holes) != len(rest):
        raise spec.error(
            m.path,
            "name",
            f"the name has {len(holes)} placeholder(s) but {where} leaves {len(rest)} axes {rest} to expand (shape {values.shape}); use one of {{i}}, {{j}}, {{k}} per axis",
            rec.describe(),
        )
    names = [spec.name.format(**{p: k + 1 for p, k in zip(holes, pos)}) for pos in np.ndindex(*rest)]
    if not names:
        raise spec.error(m.path, "source", f"{where} expands to no features (shape {values.shape})", rec.describe())
    return names, values.reshape(n, len(names))  # C order: the same order as np.ndindex


def _check_values(m: ImportMap, spec: FeatureSpec, rec: Recording, cols: np.ndarray) -> np.ndarray:
    if np.isinf(cols).any():
        row = int(np.nonzero(np.isinf(cols).any(axis=1))[0][0])
        raise spec.error(
            m.path,
            "source",
            f"{spec.source!r} in {rec.path.name} has infinite values (first at sample {row})",
            rec.describe(),
        )
    nan_rows = np.isnan(cols).any(axis=1)
    if m.on_nan == "error" and nan_rows.any():
        raise spec.error(
            m.path,
            "source",
            f"{spec.source!r} in {rec.path.name} has NaN in {int(nan_rows.sum())} samples (first at sample {int(np.argmax(nan_rows))}); "
            'set on_nan = "missing" in [dataset] to keep them as flagged missing values',
            rec.describe(),
        )
    return cols


def _label_value(m: ImportMap, spec: FeatureSpec, rec: Recording, values: np.ndarray) -> Any:
    """A label read from the file: the variable must hold one value for the whole recording."""
    distinct = np.unique(values.reshape(-1))
    if values.dtype.kind == "f":
        distinct = distinct[~np.isnan(distinct)]
    if len(distinct) != 1:
        shown = ", ".join(repr(v.item()) for v in distinct[:4]) + (", ..." if len(distinct) > 4 else "")
        raise spec.error(
            m.path,
            "source",
            f"label {spec.source!r} in {rec.path.name} must hold one value for the whole file, found {len(distinct)}: {shown}",
            rec.describe(),
        )
    value = distinct[0].item()
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    return value
