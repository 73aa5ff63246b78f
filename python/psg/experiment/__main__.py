"""``python -m psg.experiment a|b|compensation --data DIR --preset quick|paper --out REPORT_DIR``."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from typing import Any

from psg.augment import METHODS
from psg.gan.train import TrainingInterrupted

from .config import PRESETS, make_config
from .data import ExperimentError
from .resume import WORK_DIR
from .run import EXPERIMENTS, run_experiment


class Terminated(BaseException):
    """SIGTERM, raised where the process is, so that it unwinds as Ctrl-C does."""

    exit_code = 143


def _terminated(_signum: int, _frame: Any) -> None:
    raise Terminated


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m psg.experiment", description=__doc__)
    p.add_argument("experiment", choices=sorted(EXPERIMENTS))
    p.add_argument("--data", required=True, help="a psg data-set directory (with inputs/targets groups)")
    p.add_argument(
        "--preset",
        default="quick",
        choices=sorted(PRESETS),
        help="paper: the paper's sizes (GPU); quick: CPU-sized; tiny: seconds, for tests",
    )
    p.add_argument("--out", required=True, help="REPORT_DIR for report.md, results.json and figures/")
    p.add_argument("--runs", type=int, help="repetitions per condition (mean ± std)")
    p.add_argument("--seed", type=int, help="base seed")
    p.add_argument("--train-samples", type=int, help="training samples per scenario")
    p.add_argument("--test-samples", type=int, help="test samples per scenario")
    p.add_argument(
        "--augmentations", help="comma-separated psg.augment methods to compare (default: the preset's, all of them)"
    )
    p.add_argument(
        "--no-predictive",
        action="store_true",
        help="experiment A: skip TimeGAN, the predictive scores and t-SNE (the NRMSE tables are unchanged)",
    )
    p.add_argument("--device", help="torch device, e.g. cuda")
    p.add_argument(
        "--workers",
        type=int,
        help="trainings side by side, one process each (0: one per CPU core; 1: one after another). "
        "Results do not depend on it (default: the preset's; quick: 0)",
    )
    p.add_argument("--keep-generators", action="store_true", help="keep the GAN runs under REPORT_DIR/generators")
    a = p.parse_args(argv)
    augmentations = None
    if a.augmentations is not None:
        augmentations = tuple(m.strip() for m in a.augmentations.split(",") if m.strip())
        unknown = [m for m in augmentations if m not in METHODS]
        if unknown:
            p.error(f"unknown augmentation(s) {unknown}; choose from {', '.join(METHODS)}")
    cfg = make_config(
        a.preset,
        runs=a.runs,
        seed=a.seed,
        train_samples=a.train_samples,
        test_samples=a.test_samples,
        device=a.device,
        augmentations=augmentations,
        predictive=False if a.no_predictive else None,
        workers=a.workers,
    )
    if cfg.workers < 0:
        p.error(f"--workers must be >= 0, got {cfg.workers}")
    signal.signal(signal.SIGTERM, _terminated)  # like Ctrl-C: unwind, keeping what is finished
    try:
        report = run_experiment(a.experiment, a.data, cfg, a.out, keep_generators=a.keep_generators)
    except ExperimentError as e:
        print(f"psg.experiment {a.experiment}: {e}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, Terminated, TrainingInterrupted) as stop:
        code = stop.exit_code if isinstance(stop, (Terminated, TrainingInterrupted)) else 130
        print(
            f"psg.experiment {a.experiment}: stopped by {signal.Signals(code - 128).name}; finished runs are kept in "
            f"{Path(a.out) / WORK_DIR}. Run the same command again to resume.",
            file=sys.stderr,
        )
        return code
    print(report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
