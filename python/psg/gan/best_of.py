"""Seeds side by side: train K seeds of one configuration at once, one process each, and keep the run
whose best quality score is lowest (``python -m psg.train ... --best-of K``).

Why: a small GAN step uses one CPU core well and a second one hardly at all, and on Stocks the seed
decides more of a 15-minute run's discriminative score than the choice among its checkpoints does. The
quality score (:func:`psg.gan.train.quality_score`) ranks finished runs of different seeds much as the
discriminative score does (docs/models.md, "Seeds side by side"), so K seeds in the same wall time, each
on its share of the cores, and a pick by that score can do better than one run on all of them (measured
there: on Stocks the better of 2 in 4 of 5 rounds, a gain not yet shown by its interval).

Each candidate is exactly ``python -m psg.train ... --seed S --out OUT/seed-S`` with ``threads // K``
threads: its own data shuffle, held-out split, weights and noise. A budget counts from the moment the
parent starts, so process start-up is inside it. The parent writes::

    OUT/best_of.json   {"chosen": "seed-S", "mix": false, "candidates": [{seed, run, status, best_score, ...}]}
    OUT/seed-S/        each candidate's run directory

and :func:`psg.gan.generate.load_run` (so ``psg.generate`` and the experiments) given OUT uses the
chosen run; with ``--mix`` (``mix: true``) it samples every candidate alike instead, window i from
candidate i % K (:class:`psg.gan.generate.MixedGenerator`). Signals to the parent are forwarded once
each to the candidates, which checkpoint and stop as a single run does; ``--resume OUT`` continues
them all and picks again. A candidate that fails or is killed is reported by seed; the other
candidates' runs are kept. If the parent itself dies (kill -9), Linux sends each candidate SIGTERM,
so they checkpoint and stop, and ``--resume OUT`` goes on.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from psg import PsgError
from psg.gan.checkpoint import CheckpointError
from psg.gan.log import LOSS_COLUMNS

RECORD = "best_of.json"


class CandidateFailed(PsgError):
    """A candidate of a best-of run failed or was killed; the other candidates' runs are kept."""


def candidate_dir(out: Path, seed: int) -> Path:
    return Path(out) / f"seed-{seed}"


def read_record(path: Path | str) -> dict[str, Any] | None:
    """``path``'s best_of.json (the pick and the candidates), or None when ``path`` is not a best-of run."""
    record = Path(path) / RECORD
    return json.loads(record.read_text()) if record.is_file() else None


def chosen_run(path: Path | str) -> Path | None:
    """The chosen candidate's run directory when ``path`` is a best-of run, None when it is not one."""
    record = read_record(path)
    if record is None:
        return None
    chosen = record.get("chosen")
    if not chosen:
        raise CheckpointError(f"the best-of run {path} has no pick yet: continue it with --resume {path}")
    return Path(path) / chosen


def sampled_runs(path: Path | str, mix: bool | None = None) -> list[Path] | None:
    """The run directories a best-of run samples: the chosen one, or with ``mix`` (None: as the run was
    trained, ``--mix``) every candidate. None when ``path`` is not a best-of run."""
    chosen = chosen_run(path)
    if chosen is None:
        return None
    record = read_record(path) or {}
    if not (record.get("mix", False) if mix is None else mix):
        return [chosen]
    return [Path(path) / c["run"] for c in record["candidates"]]


def _candidate(conn: Any, job: Any, started: float | None) -> None:
    """Child process body: train (a TrainConfig) or resume (a run directory), then report how it ended."""
    from psg.gan.train import TrainingInterrupted, resume, train  # the child imports torch itself

    os.setpgrp()  # a terminal's Ctrl-C reaches the parent only; the parent forwards it once
    if sys.platform.startswith("linux"):  # the parent's death, even by kill -9, stops it as SIGTERM does
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # 1 = PR_SET_PDEATHSIG

    def report(*outcome: Any) -> None:
        with contextlib.suppress(OSError):  # a dead parent reads nothing; the run directory says it all
            conn.send(outcome)

    try:
        run = resume(job, progress=False) if isinstance(job, str) else train(job, progress=False, started=started)
        report("done", str(run))
    except TrainingInterrupted as stop:
        report("interrupted", stop.signum, stop.step, stop.total)
    except BaseException as exc:  # noqa: BLE001 - reported by seed in the parent
        report("failed", f"{type(exc).__name__}: {exc}")
    finally:
        conn.close()


def _last_row(path: Path) -> dict[str, str] | None:
    """The newest losses.csv row of a candidate that is still writing it (None before the first)."""
    try:
        with path.open("rb") as f:
            f.seek(max(0, f.seek(0, io.SEEK_END) - 4096))
            lines = f.read().decode(errors="replace").splitlines()
    except OSError:
        return None
    for line in reversed(lines[1:] if len(lines) > 1 else []):
        row = next(csv.DictReader([line], fieldnames=LOSS_COLUMNS), None)
        if row and row.get("step", "").isdigit() and row.get("phase"):
            return row
    return None


def _watch(out: Path, seeds: list[int], procs: list[Any], total_s: float, enabled: bool) -> None:
    """One progress row per candidate while they run: phase, step and its latest quality score (best.pt
    is the candidate's own business: its first joint scores do not count, ``quality_from``)."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    columns = (TextColumn("{task.description:<9}"), BarColumn(), TimeElapsedColumn(), TextColumn("{task.fields[now]}"))
    bars = Progress(*columns, disable=not enabled)
    t0, latest = time.perf_counter(), dict.fromkeys(seeds, "")
    with bars:
        tasks = {s: bars.add_task(f"seed {s}", total=total_s or None, now="starting") for s in seeds}
        while any(p.is_alive() for p in procs):
            for s, p in zip(seeds, procs):
                row = _last_row(candidate_dir(out, s) / "losses.csv")
                if row is None:
                    continue
                if row.get("quality"):
                    latest[s] = f" quality {float(row['quality']):.4g}"
                shown = f"{row['phase']} step {row['step']}{latest[s]}" if p.is_alive() else "done"
                bars.update(tasks[s], completed=time.perf_counter() - t0, now=shown)
            for p in procs:
                p.join(timeout=1.0 / len(procs))


def _launch(
    out: Path, seeds: list[int], jobs: list[Any], started: float | None, watch_s: float, progress: bool, mix: bool
) -> Path:
    """Run the candidates side by side, forward signals, then pick (or say which failed)."""
    from psg.gan.train import TrainingInterrupted

    ctx = mp.get_context("spawn")  # a fresh interpreter each: no forked torch thread pools
    pipes = [ctx.Pipe(duplex=False) for _ in jobs]
    procs = [ctx.Process(target=_candidate, args=(w, job, started), daemon=False) for (_, w), job in zip(pipes, jobs)]

    def forward(signum: int, _frame: Any) -> None:  # each signal once to each candidate: a second one aborts them
        for p in procs:
            if p.is_alive() and p.pid:
                os.kill(p.pid, signum)

    in_main = threading.current_thread() is threading.main_thread()
    previous = {s: signal.signal(s, forward) for s in (signal.SIGINT, signal.SIGTERM)} if in_main else {}
    try:
        for p in procs:
            p.start()
        for _, w in pipes:
            w.close()  # the child holds the only writer: EOF when it dies
        running = [
            {"seed": s, "run": candidate_dir(out, s).name, "status": "running", "pid": p.pid}
            for s, p in zip(seeds, procs)
        ]
        _write_record(out, None, running, mix)
        _watch(out, seeds, procs, watch_s, progress)
        for p in procs:
            p.join()
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    outcomes = [_outcome(r, p.exitcode) for (r, _), p in zip(pipes, procs)]
    candidates = [_candidate_record(out, s, o) for s, o in zip(seeds, outcomes)]
    done = [c for c in candidates if c["status"] == "done" and c["best_score"] is not None]
    chosen = min(done, key=lambda c: c["best_score"]) if done and len(done) == len(candidates) else None
    _write_record(out, chosen["run"] if chosen else None, candidates, mix)
    for c in candidates:  # after each candidate's own "where the time went"
        score = "-" if c["best_score"] is None else f"{c['best_score']:.4g}"
        mark = ("  <- best" if mix else "  <- chosen") if chosen is c else ""
        print(f"best-of: seed {c['seed']:<4} {c['status']:<11} best quality {score}{mark}", file=sys.stderr)
    stopped = [o for o in outcomes if o[0] == "interrupted"]
    if stopped:  # each stopped candidate saved a checkpoint of its step; the step counts are summed
        raise TrainingInterrupted(stopped[0][1], out, sum(o[2] for o in stopped), sum(o[3] for o in stopped), None)
    failed = [c for c in candidates if c["status"] != "done"]
    if failed:
        raise CandidateFailed(
            "; ".join(f"seed {c['seed']}: {c['error']}" for c in failed)
            + f". The other candidates' runs are kept under {out}; fix the cause and continue with --resume {out}"
        )
    if chosen is None:
        raise CandidateFailed(f"no candidate under {out} kept a quality score: best-of needs a held-out split")
    return out / chosen["run"]


def _outcome(reader: Any, exitcode: int | None) -> tuple[Any, ...]:
    try:
        return (
            reader.recv() if reader.poll() else ("failed", f"the process ended (exit code {exitcode}) without a report")
        )
    except EOFError:  # killed before it could report
        return ("failed", f"the process died (exit code {exitcode}) without a report")


def _write_record(out: Path, chosen: str | None, candidates: list[dict[str, Any]], mix: bool) -> None:
    rule = "the lowest best quality score"
    if mix:
        rule = "sampled: every candidate alike (window i from candidate i % K); chosen: " + rule
    record = {"chosen": chosen, "mix": mix, "rule": rule, "candidates": candidates}
    tmp = out / (RECORD + ".tmp")
    tmp.write_text(json.dumps(record, indent=2) + "\n")
    tmp.replace(out / RECORD)  # atomic: a reader sees the old record or the new one


def _candidate_record(out: Path, seed: int, outcome: tuple[Any, ...]) -> dict[str, Any]:
    run = candidate_dir(out, seed)
    summary_path = run / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    return {
        "seed": seed,
        "run": run.name,
        "status": outcome[0],
        "error": outcome[1] if outcome[0] == "failed" else None,
        "best_score": summary.get("best_score"),
        "best_step": summary.get("best_step"),
        "steps": summary.get("steps"),
        "steps_done": summary.get("steps_done"),
    }


def _threads_each(threads: int, k: int) -> int:
    return max(1, (threads or os.cpu_count() or 1) // k)


def train_best_of(cfg: Any, k: int, *, mix: bool = False, progress: bool | None = None) -> Path:
    """Train seeds ``cfg.seed .. cfg.seed + k - 1`` side by side into ``cfg.out``; the chosen run's directory.

    ``mix``: the run samples all K candidates alike (:func:`sampled_runs`), not only the chosen one.
    """
    if k < 2:
        raise ValueError(f"--best-of wants at least 2 candidates, got {k}")
    if not (cfg.holdout > 0 and cfg.quality_every > 0):
        raise ValueError(
            "--best-of picks by the quality score: it needs holdout > 0 and quality_every > 0 (cpu preset)"
        )
    out = Path(cfg.out)
    if (out / RECORD).exists() or any(candidate_dir(out, cfg.seed + i).exists() for i in range(k)):
        raise FileExistsError(f"{out} already holds a best-of run: use --resume {out} or another --out")
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()  # CLOCK_MONOTONIC: the same clock in the children
    seeds = [cfg.seed + i for i in range(k)]
    per = _threads_each(cfg.threads, k)
    jobs = [replace(cfg, seed=s, out=str(candidate_dir(out, s)), threads=per) for s in seeds]
    return _launch(out, seeds, jobs, started, 60 * cfg.budget_minutes, _show(progress), mix)


def resume_best_of(out: Path | str, *, progress: bool | None = None) -> Path:
    """Continue every candidate of a best-of run from its last checkpoint, then pick again."""
    out = Path(out)
    record = read_record(out)
    if record is None:
        raise CandidateFailed(f"{out} is not a best-of run (no {RECORD})")
    seeds = [int(c["seed"]) for c in record["candidates"]]
    missing = [s for s in seeds if not (candidate_dir(out, s) / "checkpoints").is_dir()]
    if missing:
        raise CandidateFailed(f"seeds {missing} of {out} never saved a checkpoint; start a new run instead")
    jobs = [str(candidate_dir(out, s)) for s in seeds]
    return _launch(out, seeds, jobs, None, 0.0, _show(progress), bool(record.get("mix", False)))


def _show(progress: bool | None) -> bool:
    return sys.stderr.isatty() if progress is None else progress
