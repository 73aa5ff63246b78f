"""The Net F/T CAN load cell fused into a running sampler.

python-can runs in Python, the sampler in a Rust thread, so a :class:`CanLoadCellFeeder`
thread bridges them: it requests one sample at a time from the box (:class:`CanLoadCell`:
python-can's bus, the frames decoded in Rust), on absolute deadlines at ``rate_hz``, and
pushes each wrench into a :class:`psg._psg_io.ExternalFeed`. The sampler takes the newest
push at each tick, with its age since arrival; when the box goes silent, nothing is
pushed, the age grows and the sampler flags the value stale (never carried forward as
fresh). A lost bus marks the feed disconnected until the bus is reopened.

>>> feed = ExternalFeed("loadcell", list(LOADCELL_CHANNELS))          # doctest: +SKIP
>>> feeder = CanLoadCellFeeder(CanLoadCellConfig.from_url(url), feed)  # doctest: +SKIP
>>> feeder.start(); Sampler(port, loadcell=feed) ...; feeder.stop()    # doctest: +SKIP
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Any, Callable

import can

from psg._psg_io import DeviceTimeout, ExternalFeed

from .can_loadcell import CanLoadCell, CanLoadCellConfig

DEFAULT_RATE_HZ = 50.0  # requests per second when neither the config nor the caller says
RECONNECT_S = 1.0  # pause between attempts to reopen a lost bus


@dataclass
class FeederStats:
    """What the feeder thread did (the feed's own stats carry the counts the sampler shows)."""

    pushed: int = 0  # readings pushed
    timeouts: int = 0  # requests with no answer in time (counted as gaps in the feed)
    disconnects: int = 0  # times the bus was lost
    tares: int = 0  # bias requests (0x04) sent to the box
    last_error: str | None = None  # the newest bus error, for the user


class CanLoadCellFeeder:
    """A daemon thread: request, decode, push, on absolute deadlines; ``stop()`` joins it."""

    def __init__(
        self,
        config: CanLoadCellConfig,
        feed: ExternalFeed,
        *,
        rate_hz: float | None = None,
        open_cell: Callable[[CanLoadCellConfig], CanLoadCell] = CanLoadCell,
    ) -> None:
        self.config = config
        self.feed = feed
        self.rate_hz = float(rate_hz or config.request_rate_hz or DEFAULT_RATE_HZ)
        if not 0 < self.rate_hz <= 1000:
            raise ValueError(f"rate_hz = {self.rate_hz} must be in (0, 1000]")
        self._open_cell = open_cell
        self._cell: CanLoadCell | None = None
        self._stop = threading.Event()
        self._tare = threading.Event()  # set by tare(), served by the thread before its next request
        self._thread: threading.Thread | None = None
        self.stats = FeederStats()
        self._seen = (0, 0, 0, 0)  # the cell's (malformed, gaps, duplicates, reordered) already added to the feed

    def start(self) -> None:
        """Open the bus here, so that a missing server fails now (OSError or can.CanError),
        then start the thread."""
        self._cell = self._open_cell(self.config)
        self._thread = threading.Thread(target=self._run, name="psg-can-feeder", daemon=True)
        self._thread.start()

    def tare(self) -> None:
        """Ask the thread to bias the box (request 0x04) before its next sample request;
        ``stats.tares`` counts each bias sent."""
        self._tare.set()

    def stop(self) -> None:
        """End the thread (within one read timeout), close the bus and the feed."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=self.config.timeout_s + 5.0)
        self._close_cell()
        self.feed.close()

    def _close_cell(self) -> None:
        if self._cell is not None:
            try:
                self._cell.close()
            except Exception:  # a bus already broken
                pass
            self._cell = None
            self._seen = (0, 0, 0, 0)

    def _lost(self, error: Exception) -> None:
        self.stats.disconnects += 1
        self.stats.last_error = f"{type(error).__name__}: {error}"
        self.feed.disconnected()
        self._close_cell()

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        due = time.monotonic()
        while not self._stop.is_set():
            if self._cell is None:
                try:
                    self._cell = self._open_cell(self.config)
                except (can.CanError, OSError) as e:
                    self.stats.last_error = f"{type(e).__name__}: {e}"
                    self._stop.wait(RECONNECT_S)  # retry pacing, not synchronisation
                    continue
            try:
                if self._tare.is_set():
                    self._tare.clear()
                    self._cell.bias()
                    self.stats.tares += 1
                self._read_once(self._cell)
            except (can.CanError, OSError) as e:
                self._lost(e)
                continue
            # Absolute deadlines; after a slow read, go on from now (never bunch requests).
            due = max(due + period, time.monotonic())
            self._stop.wait(max(0.0, due - time.monotonic()))

    def _read_once(self, cell: CanLoadCell) -> None:
        try:
            s = cell.read()
        except DeviceTimeout:
            self.stats.timeouts += 1
            self.feed.count(gaps=1)
            cell.drain()  # an answer that comes late is old: never push it as new
            return
        finally:
            self._count(cell)
        self.feed.push(list(s.wrench), saturated=s.overload, fault=s.status_error)  # the bridge's status rule
        self.stats.pushed += 1

    def _count(self, cell: CanLoadCell) -> None:
        """Add the decoder's new malformed frames and sample-counter gaps, duplicates and late
        answers to the feed. A late answer lowers the decoder's gap count; the feed only adds,
        so the feed keeps the highest count seen (CAN does not reorder frames on one bus)."""
        now = (cell.stats.malformed, cell.stats.gaps, cell.stats.duplicates, cell.stats.reordered)
        new = tuple(max(0, n - s) for n, s in zip(now, self._seen))
        self.feed.count(malformed=new[0], gaps=new[1], duplicates=new[2], reordered=new[3])
        self._seen = tuple(max(n, s) for n, s in zip(now, self._seen))

    def __enter__(self) -> CanLoadCellFeeder:
        self.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()
