"""What a training run reports while it runs: losses.csv, TensorBoard (when installed), progress bars."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

LOSS_COLUMNS = (
    "step",
    "phase",
    "iteration",
    "e0",
    "gs",
    "g",
    "g_u",
    "g_u_e",
    "v",
    "v_step",  # with step_moments only
    "sw",  # with sliced only
    "e",
    "d",
    "d_stepped",
    "val",
    "quality",
)


class LossLog:
    """losses.csv (and TensorBoard when it is installed). On resume, rows after the checkpoint are dropped."""

    def __init__(self, run_dir: Path, resume_step: int):
        self.path = run_dir / "losses.csv"
        rows: list[dict[str, str]] = []
        if resume_step and self.path.exists():
            with self.path.open(newline="") as f:
                rows = [r for r in csv.DictReader(f) if int(r["step"]) <= resume_step]
        self.file = self.path.open("w", newline="")
        self.writer = csv.DictWriter(self.file, fieldnames=LOSS_COLUMNS, restval="")
        self.writer.writeheader()
        self.writer.writerows(rows)
        try:
            from torch.utils.tensorboard import SummaryWriter  # optional: only when tensorboard is installed

            self.tb: Any = SummaryWriter(str(run_dir / "tensorboard"), purge_step=resume_step or None)
        except ImportError:
            self.tb = None

    def write(self, step: int, phase: str, iteration: int, parts: dict[str, float]) -> None:
        self.writer.writerow(
            {
                "step": step,
                "phase": phase,
                "iteration": iteration,
                **{k: repr(v) for k, v in parts.items() if k in LOSS_COLUMNS},
            }
        )
        self.file.flush()  # rows are readable while the run goes on
        if self.tb is not None:
            for k, v in parts.items():
                self.tb.add_scalar(f"{phase}/{k}", v, step)

    def close(self) -> None:
        self.file.close()
        if self.tb is not None:
            self.tb.close()


def progress_bars(enabled: bool) -> Any:
    """One rich bar per phase: phase, iteration/total, it/s, ETA and the latest losses."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, ProgressColumn, TextColumn, TimeRemainingColumn
    from rich.text import Text

    class Rate(ProgressColumn):
        def render(self, task: Any) -> Text:
            return Text(f"{task.speed:6.1f} it/s" if task.speed else "   -- it/s")

    return Progress(
        TextColumn("{task.description:<10}"),
        BarColumn(),
        MofNCompleteColumn(),
        Rate(),
        TimeRemainingColumn(),
        TextColumn("{task.fields[losses]}"),
        disable=not enabled,
    )


def loss_text(parts: dict[str, float]) -> str:
    return " ".join(f"{k}={v:.4g}" for k, v in parts.items() if k != "d_stepped")
