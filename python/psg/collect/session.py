"""One recording session: a started sampler, a dataset writer, and the per-episode loop.

The loop reads the sampler's rows (``read`` waits in Rust without the GIL), maps them
onto the dataset layout, journals them, commands the next duty from the seeded pattern
(real time; in virtual time the sampler thread runs the same schedule itself) and
refreshes the display. It ends an episode on its sample count, on a stop request
(SIGINT/SIGTERM set ``stop_reason``), on a lost PSoC link or when the sampler stops;
in every case it vents the gripper, waits for the device to report its valves vented,
and saves what it has.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from psg.dataset import DatasetWriter
from psg.dataset.features import FLEX_NAMES, FORCE_NAMES, PRESSURE_NAMES

from .display import LiveDisplay, LiveState
from .mapping import SAMPLER_VENTED, RowMapper

STATS_EVERY_S = 0.5  # journal the counters and refresh the display this often (host time)
VENT_CONFIRM_S = 1.0  # how long to wait for a row that shows the device vented


@dataclass
class EpisodeResult:
    entry: dict[str, Any]  # the index line of the saved episode
    disconnected: bool = False
    stopped: str | None = None  # the signal name when a stop request ended it
    device_vent: str | None = None  # "watchdog" or "overpressure" when the board vented by itself

    def summary(self) -> dict[str, Any]:
        keys = (
            "episode_index",
            "scenario",
            "behaviour",
            "sample_count",
            "complete",
            "end_reason",
            "vented",
            "drops",
            "overruns",
            "crc_errors",
            "duplicate_frames",
            "reordered_frames",
            "rate_hz_achieved",
            "jitter_p99_ms",
        )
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
        "gaps": float(sum(s.get("gaps", 0) for s in per)),  # frames really missing (docs/protocol.md)
        "duplicates": float(sum(s.get("duplicates", 0) for s in per)),
        "reordered": float(sum(s.get("reordered", 0) for s in per)),
        "malformed": float(sum(s.get("malformed", 0) for s in per)),
        "disconnects": float(sum(s.get("disconnects", 0) for s in per)),
        "p99_ms": float(stats.get("p99_ms", float("nan"))),
    }


def episode_counters(base: Mapping[str, float], now: Mapping[str, float], placeholders: int) -> dict[str, int]:
    """An episode's counters from the sampler's at its start (``base``) and now, and its placeholder rows.

    A row the sampler dropped (its buffer was full) or never took (an overrun) leaves its tick out of
    the batch, and the mapper fills that tick with a placeholder row: the placeholders already count
    every lost row once. ``drops`` adds the frames the sources lost (``gaps``), which lose no row.
    """
    d = {k: int(now[k] - base[k]) for k in base if k != "p99_ms"}
    return {
        "drops": placeholders + d["gaps"],
        "overruns": d["overruns"],
        "crc_errors": d["crc_errors"],
        "malformed_frames": d["malformed"],
        "duplicate_frames": d["duplicates"],  # arrived twice: neither data nor drops
        "reordered_frames": d["reordered"],  # arrived late: stale, not drops
        "disconnects": d["disconnects"],
        "placeholder_rows": placeholders,
        "sampler_dropped_rows": d["dropped_rows"],  # of the placeholders: the host read too slowly
    }


DEVICE_VENTS = ("watchdog", "overpressure")  # vents the board decided itself (a FAULT), not the host


def device_vent(stats: Mapping[str, Any]) -> str | None:
    """Why the board vented by itself, if it did: the sampler latches such a vent (see sampler.rs)."""
    latched = stats.get("vent_latched")
    return latched if latched in DEVICE_VENTS else None


def psoc_disconnects(stats: Mapping[str, Any]) -> int:
    """How often the PSoC link (the first source) was lost since the sampler started."""
    psoc = (stats.get("sources") or {}).get("psoc") or {}
    return int(psoc.get("disconnects", 0))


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
    live: bool = True  # command duties from here (real time); False: the sampler runs the schedule (virtual time)
    clock: Callable[[], float] = time.monotonic
    state: LiveState = field(default_factory=LiveState)

    def run(self) -> EpisodeResult:
        rec = self.writer.begin_episode(actuation=self.pattern.to_json(), rate_hz=self.rate_hz, **self.meta)
        first_stats = self.sampler.stats()
        base = sampler_counters(first_stats)
        lost_before = psoc_disconnects(first_stats)
        placeholders = 0
        self._last_ts = 0.0
        disconnected = False
        stopped_itself = False
        self.state = LiveState(episode=f"episode {rec.episode_index} ({self.meta.get('scenario')})", target=self.target)
        commanded = self.pattern.duty_at(0.0)
        # The check before every set_duty: a stats() that reported a board's own vent lets the
        # next set_duty lift it (the sampler voids one sent before any stats() reported it).
        vented_by_device: str | None = device_vent(first_stats)
        if self.live and not vented_by_device:
            self.sampler.set_duty(commanded)
        last_stats = self.clock()
        counters: dict[str, Any] = {}
        try:
            while self.mapper.next_frame < self.target and self.stopper.reason is None and not vented_by_device:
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
                    if rec.n_rows == len(feats):  # the first rows are journaled: say so once
                        self.display.log(f"psg-collect: {self.state.episode} recording into {self.writer.root}")
                    seen = q["timestamp"][np.isfinite(q["timestamp"])]
                    self._last_ts = float(seen[-1]) if len(seen) else self._last_ts
                    placeholders += int(np.isnan(q["timestamp"]).sum())
                    self._latest(feats, q)
                stats = self.sampler.stats()
                # The PSoC link was lost since the episode began, even if it is back by now (a short
                # loss may show in no row of a batch): end the episode, a reconnect checks the board.
                # A silent load cell or mocap flags rows disconnected too; only the PSoC ends it.
                if psoc_disconnects(stats) > lost_before:
                    disconnected = True
                    break
                # A board that vented itself (watchdog, overpressure) is never re-pressurised by the
                # pattern: commanding again would lift the sampler's vent latch. End the episode.
                vented_by_device = device_vent(stats)
                if vented_by_device:
                    break
                if self.live:
                    commanded = self.pattern.duty_at(self.mapper.next_frame / self.rate_hz)
                    self.sampler.set_duty(commanded)
                if len(batch["tick"]) == 0 and not self.sampler.running:
                    stopped_itself = True
                    break
                if self.clock() - last_stats >= STATS_EVERY_S:
                    last_stats = self.clock()
                    counters = self._counters(base, placeholders, rec.n_rows)
                    rec.update_stats(counters)
                    self.display.update(self.state)
        finally:
            # The sampler latches the vent, also against the duty schedule it runs in
            # virtual time, so both paths vent the same way and wait for the device's word.
            vented = vent_and_confirm(self.sampler, wait=not disconnected)
            counters = self._counters(base, placeholders, rec.n_rows)
            counters["vented"] = vented
            complete = rec.n_rows >= self.target and not disconnected and not vented_by_device
            reason = (
                "disconnect"
                if disconnected
                else f"device vented ({vented_by_device})"
                if vented_by_device
                else (self.stopper.reason or ("sampler stopped" if stopped_itself and not complete else "completed"))
            )
            self.state.note = {"disconnect": "link lost: episode saved up to the disconnect", "completed": ""}.get(
                reason, f"stopped by {reason}: saving"
            )
            self.display.update(self.state)
            entry = rec.save(complete=complete, end_reason=reason, stats=counters)
        return EpisodeResult(
            entry, disconnected=disconnected, stopped=self.stopper.reason, device_vent=vented_by_device
        )

    def _counters(self, base: Mapping[str, float], placeholders: int, rows: int) -> dict[str, Any]:
        try:
            now = sampler_counters(self.sampler.stats())
        except Exception:  # a dead link must not stop the save
            now = dict(base)
        elapsed = self._last_ts  # of the newest recorded row on the sampler clock: wall time, or rig time
        out: dict[str, Any] = {
            **episode_counters(base, now, placeholders),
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
        self.state.latest = {
            "pressure kPa": pick(PRESSURE_NAMES),
            "flex V": pick(FLEX_NAMES),
            "force N": pick(FORCE_NAMES),
        }
        self.state.ages_ms = {s: float(q[f"age_{s}_ms"][-1]) for s in self.mapper.sources}
        self.state.samples = self.mapper.next_frame


def vent_and_confirm(sampler: Any, *, wait: bool = True, timeout_s: float = VENT_CONFIRM_S) -> str:
    """Vent the gripper and hold it vented (the sampler latches the vent: a duty schedule
    on its thread is turned off); how it ended: ``"confirmed"`` (a later row carries the
    device's own VENTED flag), ``"shutdown"`` (the sampler had already stopped, e.g. at
    its last tick in virtual time: its shutdown sent VENT and STOP), ``"unconfirmed"``
    (link lost or no answer in time: the firmware watchdog vents within 500 ms of the
    last frame)."""
    try:
        sampler.vent()
    except Exception:  # the sampler stopped by itself, venting on the way out
        return "shutdown" if not sampler.running else "unconfirmed"
    if not wait:
        return "unconfirmed"
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            flags = sampler.read(0.1)["flags"]
        except Exception:
            return "unconfirmed"
        if len(flags) and int(flags[-1]) & SAMPLER_VENTED:
            return "confirmed"
        if not len(flags) and not sampler.running:
            return "shutdown"
    return "unconfirmed"
