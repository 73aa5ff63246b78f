"""Tare the load cell at the start of an episode: fingers vented, pressure settled, then bias.

An untared load cell reads its power-up offset (about 5 N on a real finger rig) in every
force column. Before each real-time episode psg-collect vents the fingers, waits until
every chamber pressure has been still for ``still_s`` (within ``timeout_s``, else
:class:`TareError`), takes the force at rest, sends the sensor's bias command (RDT 0x0042
through the sampler; Net F/T CAN 0x04 through the python-can thread) and takes the force
at rest again. What it did goes into the episode's metadata under ``tare``. The rows read
here precede the episode and are not recorded.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from psg import PsgError

FORCE_COLUMNS = ("loadcell.fx_n", "loadcell.fy_n", "loadcell.fz_n")


class TareError(PsgError):
    """The load cell could not be tared (pressure not settling, bias never sent)."""


class DeviceVentedDuringTare(PsgError):
    """The board vented itself (watchdog, overpressure) before the episode began: it must
    not be re-pressurised by the pattern, so nothing is recorded."""


def _check_device_vent(sampler: Any) -> None:
    from .session import device_vent  # the same test the episode loop applies

    reason = device_vent(sampler.stats())
    if reason:
        raise DeviceVentedDuringTare(
            f"the board vented itself ({reason}) before the episode began; nothing re-commanded"
        )


@dataclass
class TareConfig:
    enabled: bool = True  # --no-tare: False, the forces keep the sensor's offset
    still_kpa: float = (
        2.0  # settled: on every channel the means of the window's two halves differ by at most this (kPa) ...
    )
    still_s: float = (
        1.0  # ... over a window this long (sampler seconds); halves' means, not the range: the sensor's noise is ~1 kPa
    )
    timeout_s: float = 10.0  # give up settling (or waiting for the bias) after this long
    after_rows: int = 5  # rows averaged for the force after the bias (records in flight skipped first)
    skip_rows: int = 2  # rows skipped after the bias is sent: records already on their way


def _columns(sampler: Any, names: tuple[str, ...] | list[str]) -> list[int]:
    cols = list(sampler.columns)
    return [cols.index(c) for c in names if c in cols]


def _mean_force(values: np.ndarray, force: list[int]) -> list[float] | None:
    if not force or not len(values):
        return None
    f = values[:, force]
    f = f[np.all(np.isfinite(f), axis=1)]
    return [round(float(v), 6) for v in f.mean(axis=0)] if len(f) else None


def wait_settled(sampler: Any, cfg: TareConfig, clock: Callable[[], float] = time.monotonic) -> np.ndarray:
    """Read rows until every pressure channel has been still for ``still_s`` (the mean of the
    window's first half and of its second half within ``still_kpa``: a venting chamber falls
    by far more, noise averages out); returns the rows of that window. TareError after
    ``timeout_s``."""
    pressure = [j for j, c in enumerate(sampler.columns) if c.startswith("psoc.pressure") and c.endswith("_kpa")]
    window: list[tuple[float, np.ndarray]] = []
    start = clock()
    spread = float("nan")
    while clock() - start < cfg.timeout_s:
        batch = sampler.read(0.1)
        window.extend(zip((float(t) for t in batch["host_time_s"]), np.asarray(batch["values"])))
        if not window:
            if not sampler.running:
                raise TareError("the sampler stopped while waiting for the pressure to settle")
            continue
        now = window[-1][0]  # the sampler's clock of the newest row
        window = [(t, r) for t, r in window if now - t <= cfg.still_s]
        if not pressure:
            return np.array([r for _, r in window])
        rows = np.array([r for _, r in window])
        p = rows[:, pressure]
        if not np.all(np.isfinite(p)):
            continue
        if len(p) < 4 or now - window[0][0] < cfg.still_s - 1e-9 - 1.5 * _row_period(window):
            continue
        half = len(p) // 2
        spread = float(np.abs(p[half:].mean(axis=0) - p[:half].mean(axis=0)).max())
        if spread <= cfg.still_kpa:
            return rows
    raise TareError(
        f"the vented pressure did not settle (a change of at most {cfg.still_kpa:g} kPa over {cfg.still_s:g} s) "
        f"within {cfg.timeout_s:g} s (last change {spread:.2f} kPa): is a valve or the supply leaking?"
    )


def _row_period(window: list[tuple[float, np.ndarray]]) -> float:
    """The typical spacing of the window's rows (s), so a window of n rows spans (n - 1) periods."""
    return (window[-1][0] - window[0][0]) / (len(window) - 1) if len(window) > 1 else 0.0


def _wait_for(done: Callable[[], bool], sampler: Any, cfg: TareConfig, what: str, clock: Callable[[], float]) -> None:
    start = clock()
    while not done():
        if clock() - start >= cfg.timeout_s:
            raise TareError(f"{what} within {cfg.timeout_s:g} s")
        sampler.read(0.1)  # rows before the bias took effect: not recorded


def _read_rows(sampler: Any, n: int, cfg: TareConfig, clock: Callable[[], float]) -> np.ndarray:
    got: list[np.ndarray] = []
    start = clock()
    while sum(len(g) for g in got) < n and clock() - start < cfg.timeout_s:
        got.append(np.asarray(sampler.read(0.2)["values"]))
    rows = np.concatenate(got) if got else np.empty((0, len(sampler.columns)))
    return rows[:n]


def tare_loadcell(
    sampler: Any, cfg: TareConfig, *, can_feeder: Any = None, clock: Callable[[], float] = time.monotonic
) -> dict[str, Any]:
    """Vent, wait for still pressure, bias the load cell; the metadata of what was done."""
    if not cfg.enabled:
        return {"applied": False, "reason": "--no-tare"}
    if "loadcell" not in list(sampler.sources):
        return {"applied": False, "reason": "no load cell"}
    force = _columns(sampler, FORCE_COLUMNS)
    _check_device_vent(sampler)  # before vent(): a requested vent would hide the board's own latch
    sampler.vent()
    rest = wait_settled(sampler, cfg, clock)
    _check_device_vent(sampler)
    before = _mean_force(rest, force)
    if can_feeder is not None:
        sent = can_feeder.stats.tares
        can_feeder.tare()
        _wait_for(lambda: can_feeder.stats.tares > sent, sampler, cfg, "the Net F/T CAN bias was not sent", clock)
        method = "netft_can_bias"
    else:

        def tares() -> int:
            return int(((sampler.stats().get("sources") or {}).get("loadcell") or {}).get("tares", 0))

        sent = tares()
        sampler.tare()
        _wait_for(lambda: tares() > sent, sampler, cfg, "the load cell did not take the bias command", clock)
        method = "rdt_bias"
    rows = _read_rows(sampler, cfg.skip_rows + cfg.after_rows, cfg, clock)
    _check_device_vent(sampler)
    after = _mean_force(rows[cfg.skip_rows :], force)
    pressure = [j for j, c in enumerate(sampler.columns) if c.startswith("psoc.pressure") and c.endswith("_kpa")]
    return {
        "applied": True,
        "method": method,
        "force_before_n": before,  # mean force at rest before the bias: the offset removed
        "force_after_n": after,  # mean force at rest after it: about 0 within the sensor's noise
        "pressure_at_rest_kpa": [round(float(v), 3) for v in rest[:, pressure].mean(axis=0)] if pressure else None,
    }
