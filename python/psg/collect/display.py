"""The live terminal display of ``psg-collect`` (rich), refreshed a few times a second."""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from rich.console import Group
from rich.live import Live
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table


@dataclass
class LiveState:
    """What the display shows; the recording loop updates it."""

    episode: str = ""  # e.g. "episode 3 (osc-tip)"
    samples: int = 0
    target: int = 0  # samples asked for
    rate_hz: float = float("nan")  # achieved rows per second
    jitter_p99_ms: float = float("nan")
    overruns: int = 0
    crc_errors: int = 0
    drops: int = 0
    ages_ms: dict[str, float] = field(default_factory=dict)  # source -> age of its latest value
    latest: dict[str, Sequence[float]] = field(default_factory=dict)  # "pressure kPa" -> values
    note: str = ""  # e.g. "disconnected", "stopping: SIGINT"


class LiveDisplay:
    """Progress bar with elapsed time and ETA, plus a table of link health and latest values."""

    def __init__(self, enabled: bool = True) -> None:
        self.enabled = enabled
        self.progress = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            TextColumn("{task.completed}/{task.total} samples"),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
        )
        self._task: Any = None
        self._live: Live | None = None

    def __enter__(self) -> LiveDisplay:
        if self.enabled:
            self._live = Live(self._render(LiveState()), refresh_per_second=4, transient=False)
            self._live.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._live is not None:
            self._live.__exit__(None, None, None)
            if not self._live.console.is_terminal:
                self._live.console.line()  # a pipe gets the last frame without its line end
            self._live = None

    def log(self, message: str) -> None:
        """One line on stderr (a terminal shows it above the live view); nothing with --quiet."""
        if self.enabled:
            print(message, file=sys.stderr, flush=True)

    def update(self, s: LiveState) -> None:
        if self._live is not None:
            self._live.update(self._render(s))

    def _render(self, s: LiveState) -> Group:
        if self._task is None:
            self._task = self.progress.add_task(s.episode or "recording", total=max(s.target, 1))
        self.progress.update(
            self._task, description=s.episode or "recording", completed=s.samples, total=max(s.target, 1)
        )
        health = Table.grid(padding=(0, 2))
        health.add_row(
            f"rate {s.rate_hz:.2f} Hz",
            f"jitter p99 {s.jitter_p99_ms:.2f} ms",
            f"overruns {s.overruns}",
            f"CRC errors {s.crc_errors}",
            f"drops {s.drops}",
        )
        health.add_row(*(f"age {k} {_fmt(v)} ms" for k, v in s.ages_ms.items()))
        values = Table("latest", "values", box=None)
        for name, v in s.latest.items():
            values.add_row(name, "  ".join(_fmt(x) for x in v))
        parts: list[Any] = [self.progress, health, values]
        if s.note:
            parts.append(f"[yellow]{s.note}[/yellow]")
        return Group(*parts)


def _fmt(x: float) -> str:
    return "—" if x is None or not np.isfinite(x) else f"{x:.2f}"
