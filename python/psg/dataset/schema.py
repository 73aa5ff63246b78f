"""Columns of an episode file: the quality columns, the flag bits, and the Arrow schema.

An episode file holds the quality columns first, then the features in layout order.
Every row is one tick of the sampler: ``frame_index`` is contiguous from 0, and a tick
for which a source delivered nothing (or only a stale value) keeps its row with NaN in
those features and the matching flag bit set. Nothing is ever interpolated.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
import pyarrow as pa

from psg.dataset.features import FeatureLayout

# --- flag bits (uint32 "flags" column) ----------------------------------------------------
FLAG_MISSING = 1 << 0  # at least one feature of this row is NaN (missing or stale)
FLAG_TICK_DROPPED = 1 << 1  # no device sample at all for this tick: a placeholder row
FLAG_OVERRUN = 1 << 2  # the sampler woke late for this tick (beyond its overrun threshold)
FLAG_VENTED = 1 << 3  # the device reported its valves vented
FLAG_DEVICE_FAULT = 1 << 4  # the device reported a fault (watchdog, ADC, overpressure)
FLAG_SOURCE_STALE_SHIFT = 8  # bit 8 + k: source k (quality.sources[k]) missing or stale

FLAG_NAMES = {
    "missing": FLAG_MISSING,
    "tick_dropped": FLAG_TICK_DROPPED,
    "overrun": FLAG_OVERRUN,
    "vented": FLAG_VENTED,
    "device_fault": FLAG_DEVICE_FAULT,
}


def source_stale_flag(k: int) -> int:
    """Flag bit of source ``k`` (its position in :attr:`QualitySpec.sources`)."""
    return 1 << (FLAG_SOURCE_STALE_SHIFT + k)


@dataclass(frozen=True)
class QualitySpec:
    """Which quality columns an episode file carries besides the always-present ones.

    Always: ``frame_index`` (int64), ``timestamp`` (float64 s from episode start, host
    monotonic) and ``flags`` (uint32). Optional: ``device_time_us`` (int64, null when
    there was no device sample), one ``duty_<i>`` per actuated channel (commanded duty,
    fraction 0..1) and one ``age_<source>_ms`` per source (age of the value used, NaN
    when the source had never delivered).
    """

    duty_channels: int = 0  # number of commanded-duty columns (3 for the gripper)
    sources: tuple[str, ...] = ()  # source names, e.g. ("device", "loadcell", "mocap")
    device_time: bool = False  # whether a device_time_us column exists

    @property
    def columns(self) -> list[str]:
        cols = ["frame_index", "timestamp"]
        if self.device_time:
            cols.append("device_time_us")
        cols += [f"duty_{i}" for i in range(1, self.duty_channels + 1)]
        cols += [f"age_{s}_ms" for s in self.sources]
        cols.append("flags")
        return cols

    def arrow_type(self, name: str) -> pa.DataType:
        if name in ("frame_index", "device_time_us"):
            return pa.int64()
        if name == "flags":
            return pa.uint32()
        return pa.float64()

    def to_json(self) -> dict[str, Any]:
        return {
            "columns": self.columns,
            "dtypes": {c: str(self.arrow_type(c)) for c in self.columns},
            "duty_channels": self.duty_channels,
            "sources": list(self.sources),
            "device_time": self.device_time,
            "flags": {**FLAG_NAMES, **{f"{s}_stale": source_stale_flag(k) for k, s in enumerate(self.sources)}},
        }

    @classmethod
    def from_json(cls, q: Mapping[str, Any]) -> QualitySpec:
        return cls(
            duty_channels=int(q.get("duty_channels", 0)),
            sources=tuple(q.get("sources", ())),
            device_time=bool(q.get("device_time", False)),
        )


def arrow_schema(
    layout: FeatureLayout, quality: QualitySpec, metadata: Mapping[bytes, bytes] | None = None
) -> pa.Schema:
    fields = [pa.field(c, quality.arrow_type(c), nullable=(c == "device_time_us")) for c in quality.columns]
    fields += [pa.field(n, pa.float64()) for n in layout.names]
    return pa.schema(fields, metadata=metadata)


def rows_to_table(
    rows: np.ndarray, layout: FeatureLayout, quality: QualitySpec, metadata: Mapping[bytes, bytes] | None = None
) -> pa.Table:
    """Turn journal rows (n, Q+F) float64 -- quality columns then features -- into a typed table."""
    cols = quality.columns + list(layout.names)
    if rows.ndim != 2 or rows.shape[1] != len(cols):
        raise ValueError(f"rows must be (n, {len(cols)}), got {rows.shape}")
    schema = arrow_schema(layout, quality, metadata)
    arrays = []
    for j, f in enumerate(schema):
        col = rows[:, j]
        if pa.types.is_floating(f.type):
            arrays.append(pa.array(col, type=f.type))
        else:
            mask = np.isnan(col)
            if mask.any() and not f.nullable:
                raise ValueError(f"column {f.name!r} has missing values")
            ints = np.where(mask, 0, col).astype(np.int64)
            arrays.append(pa.array(ints, type=f.type, mask=mask if mask.any() else None))
    return pa.Table.from_arrays(arrays, schema=schema)


def missing_flags(features: np.ndarray) -> np.ndarray:
    """``FLAG_MISSING`` where a row has any NaN feature, else 0 (uint32)."""
    return np.where(np.isnan(features).any(axis=1), FLAG_MISSING, 0).astype(np.uint32)


def column_names(layout: FeatureLayout, quality: QualitySpec) -> Sequence[str]:
    return quality.columns + list(layout.names)
