"""Seeded actuation patterns: the commanded duty of each finger as a function of episode time.

Both patterns are pure functions of ``(seed, t)``: the same seed gives the same
commands, and ``to_json`` goes into the episode's metadata so a recording can be
reproduced. Duties are fractions 0..1 of the PWM period; the sampler still clamps
against the pressure limit (the first line of defence stays in the bridge).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np


@dataclass
class OscillatoryPattern:
    """A gradual raised-cosine oscillation between ``low`` and ``high``, the same for every finger.

    Each cycle starts and ends at ``low``; its period is drawn (seeded) from
    ``[period_min_s, period_max_s]``, so a long episode covers several speeds.
    """

    n_channels: int = 3  # fingers driven with the same duty
    low: float = 0.50  # duty at the bottom of each cycle (fraction 0..1)
    high: float = 0.78  # duty at the top of each cycle
    period_min_s: float = 20.0  # shortest cycle, s ("periods of tens of seconds")
    period_max_s: float = 60.0  # longest cycle, s
    seed: int = 0  # draws the cycle periods
    _starts: list[float] = field(default_factory=list, repr=False)  # cycle start times, s
    _periods: list[float] = field(default_factory=list, repr=False)

    name = "oscillatory"

    def __post_init__(self) -> None:
        _check_limits(self.low, self.high)
        if not 0 < self.period_min_s <= self.period_max_s:
            raise ValueError("need 0 < period_min_s <= period_max_s")
        self._rng = np.random.default_rng(self.seed)

    def _cycle(self, t: float) -> tuple[float, float]:
        while not self._starts or self._starts[-1] + self._periods[-1] <= t:
            start = self._starts[-1] + self._periods[-1] if self._starts else 0.0
            self._starts.append(start)
            self._periods.append(float(self._rng.uniform(self.period_min_s, self.period_max_s)))
        i = bisect.bisect_right(self._starts, t) - 1
        return self._starts[i], self._periods[i]

    def duty_at(self, t: float) -> list[float]:
        start, period = self._cycle(max(t, 0.0))
        phase = (max(t, 0.0) - start) / period
        d = self.low + (self.high - self.low) * 0.5 * (1.0 - math.cos(2.0 * math.pi * phase))
        return [d] * self.n_channels

    def to_json(self) -> dict[str, Any]:
        d = {k: v for k, v in asdict(self).items() if not k.startswith("_")}
        return {"pattern": self.name, **d}


@dataclass
class RandomPattern:
    """Pseudo-random duty levels in ``[low, high]``, each held for a random time, independent per finger."""

    n_channels: int = 3  # fingers, each with its own level sequence
    low: float = 0.50  # lowest level (the original rig used 50-78 %)
    high: float = 0.78  # highest level
    hold_min_s: float = 1.0  # shortest hold of one level, s
    hold_max_s: float = 5.0  # longest hold, s
    seed: int = 0  # draws levels and hold times
    _changes: list[list[float]] = field(default_factory=list, repr=False)  # per finger: level start times
    _levels: list[list[float]] = field(default_factory=list, repr=False)

    name = "random"

    def __post_init__(self) -> None:
        _check_limits(self.low, self.high)
        if not 0 < self.hold_min_s <= self.hold_max_s:
            raise ValueError("need 0 < hold_min_s <= hold_max_s")
        # one generator per finger, so finger k's sequence does not depend on how far others ran
        self._rngs = [np.random.default_rng([self.seed, k]) for k in range(self.n_channels)]
        self._changes = [[] for _ in range(self.n_channels)]
        self._levels = [[] for _ in range(self.n_channels)]
        self._ends = [0.0] * self.n_channels

    def _level(self, k: int, t: float) -> float:
        rng, changes, levels = self._rngs[k], self._changes[k], self._levels[k]
        while self._ends[k] <= t or not changes:
            changes.append(self._ends[k])
            levels.append(float(rng.uniform(self.low, self.high)))
            self._ends[k] += float(rng.uniform(self.hold_min_s, self.hold_max_s))
        return levels[bisect.bisect_right(changes, t) - 1]

    def duty_at(self, t: float) -> list[float]:
        return [self._level(k, max(t, 0.0)) for k in range(self.n_channels)]

    def to_json(self) -> dict[str, Any]:
        d = {k: v for k, v in asdict(self).items() if not k.startswith("_")}
        return {"pattern": self.name, **d}


def _check_limits(low: float, high: float) -> None:
    if not 0.0 <= low <= high <= 1.0:
        raise ValueError(f"duty limits must satisfy 0 <= low <= high <= 1, got {low}, {high}")


def make_pattern(
    actuation: str, *, n_channels: int, seed: int, low: float, high: float, **timing: float
) -> OscillatoryPattern | RandomPattern:
    """``"osc"``/``"oscillatory"`` or ``"rand"``/``"random"`` with limits and timing overrides."""
    if actuation in ("osc", "oscillatory"):
        return OscillatoryPattern(
            n_channels=n_channels,
            low=low,
            high=high,
            seed=seed,
            **{k: v for k, v in timing.items() if k.startswith("period")},
        )
    if actuation in ("rand", "random"):
        return RandomPattern(
            n_channels=n_channels,
            low=low,
            high=high,
            seed=seed,
            **{k: v for k, v in timing.items() if k.startswith("hold")},
        )
    raise ValueError(f"unknown actuation {actuation!r}: expected oscillatory or random")
