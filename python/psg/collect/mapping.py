"""From the sampler's rows to dataset rows: the feature columns, the quality columns, the flags.

The sampler (``psg._psg_io.Sampler``) names its columns ``<source>.<channel>``:
``psoc.pressure0_kpa``, ``psoc.flex0_v``, ``psoc.cmd_duty0``, ``loadcell.fx_n``,
``mocap.f1_m01_x_mm``. Feature ``pressure_1`` is ``psoc.pressure0_kpa`` and so on
(see :func:`psg.collect.robots.sampler_sources`). What this module guarantees:

- a tick with no row (skipped or dropped by the sampler) becomes a placeholder row:
  features NaN, ``FLAG_TICK_DROPPED | FLAG_MISSING``; so ``frame_index`` stays contiguous;
- a source the sampler flags stale or missing has its features set to NaN, never its
  last value carried forward, and its source bit set;
- a feature whose source is absent (``--loadcell none``) is NaN and flagged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from psg._psg_io import ROW_FLAGS, duty_columns
from psg.collect.robots import ROBOTS, sampler_sources
from psg.dataset.features import FeatureLayout
from psg.dataset.schema import (
    FLAG_DEVICE_FAULT,
    FLAG_MISSING,
    FLAG_OVERRUN,
    FLAG_TICK_DROPPED,
    FLAG_VENTED,
    QualitySpec,
    source_stale_flag,
)

# The sampler's row-flag bits this module reads, as the bridge defines them (psg_io row_flags).
SAMPLER_STALE = ROW_FLAGS["STALE"]
SAMPLER_MISSING = ROW_FLAGS["MISSING"]
SAMPLER_VENTED = ROW_FLAGS["VENTED"]
SAMPLER_FAULT = ROW_FLAGS["FAULT"]
SAMPLER_WATCHDOG = ROW_FLAGS["WATCHDOG"]
SAMPLER_AFTER_OVERRUN = ROW_FLAGS["AFTER_OVERRUN"]
SAMPLER_STALE_SOURCE_BASE = ROW_FLAGS["STALE_SOURCE_BASE"]  # a bit index: source i's stale bit is 1 << (base + i)


def gripper_sources() -> dict[str, str]:
    """Feature name -> sampler column for the gripper rig (any robot: :func:`psg.collect.robots.sampler_sources`)."""
    return sampler_sources(ROBOTS["psg"])


@dataclass
class RowMapper:
    """Maps sampler batches onto one episode's rows; keeps the tick of the episode's first row."""

    layout: FeatureLayout
    columns: Sequence[str]  # the sampler's column names
    sources: Sequence[str]  # the sampler's source names (flag bit order)
    feature_sources: Mapping[str, str]  # feature -> sampler column
    duty_channels: int  # commanded duties to record

    def __post_init__(self) -> None:
        pos = {c: j for j, c in enumerate(self.columns)}
        self._feat_cols = np.array([pos.get(self.feature_sources.get(n, ""), -1) for n in self.layout.names])
        owner = [self.feature_sources.get(n, ".").split(".", 1)[0] for n in self.layout.names]
        # per sampler source: which features belong to it (made NaN when it is stale)
        self._source_feats = [np.array([o == s for o in owner]) for s in self.sources]
        self._duty_cols = [pos.get(c, -1) for c in duty_columns(self.duty_channels)]
        self.first_tick: int | None = None
        self.next_frame = 0
        self.t0: float | None = None  # host time of the first row, s

    @property
    def quality(self) -> QualitySpec:
        return QualitySpec(duty_channels=self.duty_channels, sources=tuple(self.sources), device_time=True)

    @property
    def unmapped(self) -> list[str]:
        """Features with no sampler column (always NaN, e.g. the forces with --loadcell none)."""
        return [n for n, j in zip(self.layout.names, self._feat_cols) if j < 0]

    def map(
        self, batch: Mapping[str, Any], commanded: Sequence[float] | None = None
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """``(features (n, F), quality columns)`` for one ``Sampler.read`` batch, gaps filled."""
        tick = np.asarray(batch["tick"], dtype=np.int64)
        if len(tick) == 0:
            return np.empty((0, self.layout.n_features)), {}
        if self.first_tick is None:
            self.first_tick = int(tick[0])
            self.t0 = float(np.asarray(batch["host_time_s"])[0])
        frame = tick - self.first_tick
        keep = frame >= self.next_frame  # never rewrite a frame already recorded
        frame, idx = frame[keep], np.nonzero(keep)[0]
        if len(frame) == 0:
            return np.empty((0, self.layout.n_features)), {}
        n = int(frame[-1]) - self.next_frame + 1
        slot = frame - self.next_frame  # row of each sampler row in the filled output
        values = np.asarray(batch["values"], dtype=np.float64).reshape(len(tick), -1)[idx]
        sflags = np.asarray(batch["flags"], dtype=np.int64)[idx]
        ages = np.asarray(batch["ages_ms"], dtype=np.float64).reshape(len(tick), -1)[idx]

        feats = np.full((n, self.layout.n_features), np.nan)
        have = self._feat_cols >= 0
        got = values[:, self._feat_cols[have]]
        flags = np.full(n, FLAG_TICK_DROPPED, dtype=np.uint32)
        row_flags = np.zeros(len(slot), dtype=np.uint32)
        for k, owned in enumerate(self._source_feats):
            bit = SAMPLER_STALE_SOURCE_BASE + min(k, 15)
            stale = (sflags >> bit) & 1 == 1
            if stale.any() and owned.any():
                cols = owned[have]
                got[np.ix_(stale, cols)] = np.nan  # stale is missing: never carry the old value
            row_flags |= np.where(stale, source_stale_flag(k), 0).astype(np.uint32)
        feats[np.ix_(slot, np.nonzero(have)[0])] = got
        row_flags |= np.where(sflags & SAMPLER_AFTER_OVERRUN, FLAG_OVERRUN, 0).astype(np.uint32)
        row_flags |= np.where(sflags & SAMPLER_VENTED, FLAG_VENTED, 0).astype(np.uint32)
        row_flags |= np.where(sflags & (SAMPLER_FAULT | SAMPLER_WATCHDOG), FLAG_DEVICE_FAULT, 0).astype(np.uint32)
        flags[slot] = row_flags
        flags |= np.where(np.isnan(feats).any(axis=1), FLAG_MISSING, 0).astype(np.uint32)

        host = np.full(n, np.nan)
        # The sampler's clock counts whole nanoseconds: round the difference back to them, so that a row
        # on the schedule (always, in virtual time) is stored as k / fps exactly, not 0.09999999999999998.
        host[slot] = np.round(np.asarray(batch["host_time_s"], dtype=np.float64)[idx] - self.t0, 9)
        dev = np.full(n, np.nan)
        dev[slot] = np.asarray(batch["device_time_us"], dtype=np.float64)[idx]
        quality: dict[str, np.ndarray] = {
            "frame_index": np.arange(self.next_frame, self.next_frame + n),
            "timestamp": host,
            "device_time_us": dev,
            "flags": flags,
        }
        for i, j in enumerate(self._duty_cols):
            d = np.full(n, np.nan)
            if j >= 0:
                d[slot] = values[:, j]
            elif commanded is not None:
                d[slot] = commanded[i]
            quality[f"duty_{i + 1}"] = d
        for k, s in enumerate(self.sources):
            a = np.full(n, np.nan)
            a[slot] = ages[:, k]
            quality[f"age_{s}_ms"] = a
        self.next_frame += n
        return feats, quality
