"""Glue: prepare the data, run one experiment, write the report."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Callable

from psg.models.threads import torch_threads

from .config import ExperimentConfig
from .data import prepare
from .experiments import run_a, run_b, run_compensation
from .report import write
from .resume import run_store

EXPERIMENTS = {"a": run_a, "b": run_b, "compensation": run_compensation}


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run_experiment(
    experiment: str,
    data: str | Path,
    cfg: ExperimentConfig,
    out: str | Path,
    log: Callable[[str], None] = _stderr,
    keep_generators: bool = False,
) -> Path:
    """Run ``experiment`` on the data set ``data``; returns the path of report.md."""
    if experiment not in EXPERIMENTS:
        raise ValueError(f"unknown experiment {experiment!r}; choose from {sorted(EXPERIMENTS)}")
    t0 = time.perf_counter()
    plain_log = log
    log = lambda msg: plain_log(f"[{time.perf_counter() - t0:7.1f} s] {msg}")  # noqa: E731
    with torch_threads(cfg.threads):  # a library call leaves the process as it found it
        p = prepare(data, cfg)
        out = Path(out)
        log(f"{experiment}: {len(p.train)} training / {len(p.test)} test windows; targets {list(p.target_cols)}")
        with run_store(out, experiment, cfg, p.test.x) as store:  # finished runs survive Ctrl-C / SIGTERM
            if store.finished():
                log(f"resuming: {store.finished()} finished runs in {store.root}")
            gen_dir = out / "generators" if keep_generators else store.generators
            gen_dir.mkdir(parents=True, exist_ok=True)
            result = EXPERIMENTS[experiment](p, cfg, gen_dir, log)
    report = write(out, experiment, p, cfg, str(data), result, time.perf_counter() - t0)
    store.remove()  # the report holds every number now
    return report
