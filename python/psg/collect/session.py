"""One recording session: a started sampler, a dataset writer, and the per-episode loop.

The loop reads the sampler's rows (``read`` waits in Rust without the GIL), maps them
onto the dataset layout, journals them, commands the next duty from the seeded pattern
and refreshes the display. It ends an episode on its sample count, on a stop request
(SIGINT/SIGTERM set ``stop_reason``) or on a lost link; in every case it vents the
gripper and saves what it has.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from psg.dataset import DatasetWriter
from psg.features import FLEX_NAMES, FORCE_NAMES, PRESSURE_NAMES

from .display import LiveDisplay, LiveState
from .mapping import RowMapper

STATS_EVERY_S = 0.5  # journal the counters and refresh the display this often (host time)


@dataclass
class EpisodeResult:
    entry: dict[str, Any]  # the index line of the saved episode
    disconnected: bool = False
    stopped: str | None = None  # the signal name when a stop request ended it

    def summary(self) -> dict[str, Any]:
        keys = ("episode_index", "scenario", "behaviour", "sample_count", "complete", "end_reason", "drops", "overruns", "crc_errors", "rate_hz_achieved", "jitter_p99_ms")
        return {k: self.entry.get(k) for k in keys}


@dataclass
class Stopper:
    """Set by the signal handlers; polled by the loop between reads."""

    reason: str | None = None

    def request(self, reason: str) -> None:
        self.reason = self.reason or reason


def sampler_counters(stats: Mapping[str, Any]) -> dict[str, float]:
    """The counters a dataset stores, from ``Sampler.stats()`` (cumulative since start)."""
    sources = stats.get("sources") or {}
    items = sources.items() if isinstance(sources, Mapping) else sources
    per = [s for _, s in items]
    return {
        "overruns": float(stats.get("overruns", 0)),
        "dropped_rows": float(stats.get("dropped_rows", 0)),
        "crc_errors": float(sum(s.get("crc_errors", 0) for s in per)),
        "gaps": float(sum(s.get("gaps", 0) for s in per)),
        "malformed": float(sum(s.get("malformed", 0) for s in per)),
        "disconnects": float(sum(s.get("disconnects", 0) for s in per)),
        "p99_ms": float(stats.get("p99_ms", float("nan"))),
    }


@dataclass
class EpisodeLoop:
    sampler: Any  # psg._psg_io.Sampler, started
    writer: DatasetWriter
    mapper: RowMapper
    pattern: Any  # OscillatoryPattern | RandomPattern
    rate_hz: float
    target: int  # samples to record
    meta: dict[str, Any]  # scenario, behaviour, seed, firmware, ...
    display: LiveDisplay
    stopper: Stopper
    read_timeout_s: float = 0.25  # longest wait for rows, so a stop request is seen quickly
    clock: Callable[[], float] = time.monotonic
    state: LiveState = field(default_factory=LiveState)

    def run(self) -> EpisodeResult:
        rec = self.writer.begin_episode(actuation=self.pattern.to_json(), rate_hz=self.rate_hz, **self.meta)
        base = sampler_counters(self.sampler.stats())
        placeholders = 0
        disconnected = False
        self.state = LiveState(episode=f"episode {rec.episode_index} ({self.meta.get('scenario')})", target=self.target)
        commanded = self.pattern.duty_at(0.0)
        self.sampler.set_duty(commanded)
        t_first = None
        last_stats = self.clock()
        counters: dict[str, Any] = {}
        try:
            while self.mapper.next_frame < self.target and self.stopper.reason is None:
                try:
                    batch = self.sampler.read(self.read_timeout_s)
                except ConnectionError:
                    disconnected = True
                    break
                feats, q = self.mapper.map(batch, commanded)
                if len(feats):
                    over = self.mapper.next_frame - self.target  # never record past the target
                    if over > 0:
                        feats, q = feats[:-over], {k: v[:-over] for k, v in q.items()}
                    rec.add(feats, q)
                    placeholders += int(np.isnan(q["timestamp"]).sum())
                    t_first = t_first if t_first is not None else self.clock()
                    self._latest(feats, q)
                commanded = self.pattern.duty_at(self.mapper.next_frame / self.rate_hz)
                self.sampler.set_duty(commanded)
                if RowMapper.disconnected(batch):
                    disconnected = True
                    break
                if self.clock() - last_stats >= STATS_EVERY_S:
                    last_stats = self.clock()
                    counters = self._counters(base, placeholders, rec.n_rows, t_first)
                    rec.update_stats(counters)
                    self.display.update(self.state)
        finally:
            _vent(self.sampler)
            counters = self._counters(base, placeholders, rec.n_rows, t_first)
            complete = rec.n_rows >= self.target and not disconnected
            reason = "disconnect" if disconnected else (self.stopper.reason or "completed")
            self.state.note = {"disconnect": "link lost: episode saved up to the disconnect", "completed": ""}.get(reason, f"stopped by {reason}: saving")
            self.display.update(self.state)
            entry = rec.save(complete=complete, end_reason=reason, stats=counters)
        return EpisodeResult(entry, disconnected=disconnected, stopped=self.stopper.reason)

    def _counters(self, base: Mapping[str, float], placeholders: int, rows: int, t_first: float | None) -> dict[str, Any]:
        try:
            now = sampler_counters(self.sampler.stats())
        except Exception:  # a dead link must not stop the save
            now = dict(base)
        d = {k: now[k] - base[k] for k in base if k != "p99_ms"}
        elapsed = self.clock() - t_first if t_first is not None else 0.0
        out = {
            "drops": int(placeholders + d["dropped_rows"] + d["gaps"]),
            "overruns": int(d["overruns"]),
            "crc_errors": int(d["crc_errors"]),
            "malformed_frames": int(d["malformed"]),
            "disconnects": int(d["disconnects"]),
            "placeholder_rows": int(placeholders),
            "jitter_p99_ms": now["p99_ms"],
            "rate_hz_achieved": (rows - 1) / elapsed if elapsed > 0 and rows > 1 else None,
        }
        self.state.samples = rows
        self.state.drops, self.state.overruns, self.state.crc_errors = out["drops"], out["overruns"], out["crc_errors"]
        self.state.jitter_p99_ms = now["p99_ms"]
        self.state.rate_hz = out["rate_hz_achieved"] or float("nan")
        return out

    def _latest(self, feats: np.ndarray, q: Mapping[str, np.ndarray]) -> None:
        names = self.writer.layout.names
        row = feats[-1]
        pick = lambda cols: [row[names.index(c)] for c in cols if c in names]  # noqa: E731
        self.state.latest = {"pressure kPa": pick(PRESSURE_NAMES), "flex V": pick(FLEX_NAMES), "force N": pick(FORCE_NAMES)}
        self.state.ages_ms = {s: float(q[f"age_{s}_ms"][-1]) for s in self.mapper.sources}
        self.state.samples = self.mapper.next_frame


def _vent(sampler: Any) -> None:
    try:
        sampler.vent()
    except Exception:  # the link may be gone; the firmware watchdog vents within 500 ms then
        pass
