"""A data set read for system identification: per channel pressure, flex and (if recorded)
the commanded duty; per finger its markers; the force columns; per episode its behaviour.

It reads the declared groups (``inputs``, ``targets.force``, ``targets.markers``), never
fixed column numbers, so a gripper recording, a single finger and an imported data set
(``docs/import.md``) read alike. What it cannot fit from raises :class:`FitDataError`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from psg import PsgError

MIN_SAMPLES = 200  # fewer rows than this leave every estimate to noise (20 s at 10 Hz)
# marker_f1_m03_x (psg-collect) or marker_03_x (an import map's template): finger, marker, axis
_MARKER = re.compile(r"^marker_(?:f(\d+)_)?m?(\d+)_([a-z])$")


class FitDataError(PsgError, ValueError):
    """The data set cannot be fitted (no pressure or flex inputs, too short, unreadable)."""


@dataclass
class EpisodeSignals:
    """One episode's signals, each (T, channels) or (T, ...); NaN = missing."""

    behaviour: str  # "free" or "tip" (the episode's label; "free" when unlabelled)
    scenario: str  # the episode's scenario label, or "" when unlabelled
    pressure: np.ndarray  # (T, C) kPa gauge
    flex: np.ndarray  # (T, C) V
    duty: np.ndarray | None  # (T, C) commanded duty 0..1, None when not recorded (imports)
    markers: np.ndarray | None  # (T, C, M, A) mm: finger, marker along it, axis; None without markers
    force: np.ndarray | None  # (T, K) N, the targets.force columns in their order
    tared: bool  # psg-collect tared the load cell before the episode (its offset is gone)
    data: np.ndarray = field(repr=False)  # (T, F) every feature, the data set's column order


@dataclass
class Recording:
    """The data set, grouped for fitting."""

    root: Path
    fps: float  # Hz
    feature_names: list[str]
    pressure_names: list[str]  # per channel
    flex_names: list[str]
    force_names: list[str]
    marker_names: list[list[list[str]]]  # [finger][marker][axis] feature names
    episodes: list[EpisodeSignals]

    @property
    def n_channels(self) -> int:
        return len(self.pressure_names)

    @property
    def n_samples(self) -> int:
        return sum(len(e.pressure) for e in self.episodes)

    @property
    def has_duty(self) -> bool:
        return all(e.duty is not None for e in self.episodes)

    @property
    def has_markers(self) -> bool:
        return bool(self.marker_names)

    def of(self, behaviour: str) -> list[EpisodeSignals]:
        return [e for e in self.episodes if e.behaviour == behaviour]


def _channel_order(names: list[str]) -> list[str]:
    """Channel features in channel order (pressure_1, pressure_2, ...; a lone ``pressure`` stays)."""
    return sorted(names, key=lambda n: [int(x) for x in re.findall(r"\d+", n)] or [0])


def _marker_table(names: list[str]) -> list[list[list[str]]]:
    table: dict[int, dict[int, dict[str, str]]] = {}
    for n in names:
        m = _MARKER.match(n)
        if m is None:
            raise FitDataError(f"targets.markers: cannot tell finger, marker and axis from {n!r}")
        finger = int(m.group(1) or 1)
        table.setdefault(finger, {}).setdefault(int(m.group(2)), {})[m.group(3)] = n
    out = []
    for f in sorted(table):
        markers = [table[f][k] for k in sorted(table[f])]
        axes = sorted(markers[0])
        if any(sorted(m) != axes for m in markers):
            raise FitDataError(f"targets.markers: finger {f}'s markers do not all have the axes {axes}")
        out.append([[m[a] for a in axes] for m in markers])
    return out


def read_recording(root: str | Path) -> Recording:
    """The data set at ``root``, grouped; :class:`FitDataError` says why it cannot be fitted."""
    import psg.dataset as D

    try:
        ds = D.load(root)
    except (OSError, ValueError) as e:
        raise FitDataError(f"{root}: not a readable psg data set: {e}") from None
    inputs = list(ds.groups.get("inputs", []))
    pressure = _channel_order([n for n in inputs if "pressure" in n])
    flex = _channel_order([n for n in inputs if "flex" in n])
    missing = [what for what, cols in (("pressure", pressure), ("flex", flex)) if not cols]
    if missing:
        raise FitDataError(
            f"{root}: the inputs group has no {' and no '.join(missing)} feature (inputs: {inputs}); "
            "the fitter needs a pressure and a flex input per channel"
        )
    if len(pressure) != len(flex):
        raise FitDataError(f"{root}: {len(pressure)} pressure inputs but {len(flex)} flex inputs")
    targets = ds.groups.get("targets", {})
    force = list(targets.get("force", []))
    markers = _marker_table(list(targets.get("markers", [])))
    if markers and len(markers) != len(pressure):
        raise FitDataError(f"{root}: markers of {len(markers)} fingers but {len(pressure)} pressure channels")
    cols = {n: i for i, n in enumerate(ds.feature_names)}
    episodes = []
    for e in ds.episodes:
        d = e.data
        q = e.quality
        duty_cols = [f"duty_{c + 1}" for c in range(len(pressure))]
        duty = None
        if all(c in q.column_names for c in duty_cols):
            duty = np.column_stack([np.asarray(q.column(c).to_numpy(zero_copy_only=False), float) for c in duty_cols])
        mk = None
        if markers:
            mk = np.stack(
                [np.stack([d[:, [cols[a] for a in m]] for m in finger], axis=1) for finger in markers], axis=1
            )
        tare = e.meta.get("tare") or {}
        episodes.append(
            EpisodeSignals(
                behaviour=str(e.meta.get("behaviour") or "free"),
                scenario=str(e.meta.get("scenario") or ""),
                pressure=d[:, [cols[n] for n in pressure]],
                flex=d[:, [cols[n] for n in flex]],
                duty=duty,
                markers=mk,
                force=d[:, [cols[n] for n in force]] if force else None,
                tared=bool(tare.get("applied", False)),
                data=d,
            )
        )
    rec = Recording(Path(root), float(ds.fps), list(ds.feature_names), pressure, flex, force, markers, episodes)
    if rec.n_samples < MIN_SAMPLES:
        raise FitDataError(
            f"{root}: {rec.n_samples} samples is too short to fit; need at least {MIN_SAMPLES} "
            f"({MIN_SAMPLES / rec.fps:g} s at {rec.fps:g} Hz)"
        )
    return rec
