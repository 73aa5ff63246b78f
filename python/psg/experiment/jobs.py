"""An experiment's independent trainings side by side: up to ``workers`` forked processes at a time.

One inference model or GAN trains on one torch thread and leaves the second core idle, so experiment A
on 2 cores took twice its CPU time. Each job here is a closure run in a forked child:

- fork, not spawn: the child inherits the prepared windows and the training set it was built for,
  copy-on-write, so nothing of hundreds of MB is pickled, and the closure needs no pickling at all;
- the child does exactly what the parent would have done inline (the same seeds, one torch thread),
  so a result does not depend on ``workers`` (tests/test_experiment_jobs.py checks it);
- a child hands its result back as files in ``tmp``: a :class:`Scored` as JSON + .npy (the resume
  store's format), anything else as JSON. Nothing is unpickled.

With ``workers`` <= 1 a job runs inline when it is submitted, as before.
"""

from __future__ import annotations

import functools
import json
import multiprocessing
import multiprocessing.connection
import os
import signal
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any, Callable, Generic, TypeVar

import numpy as np

from .data import ExperimentError
from .scored import Scored

T = TypeVar("T")
MAX_AUTO_WORKERS = 8  # each child holds a training set and a model: bound the memory of `workers = 0`


def _write(value: Any, base: Path) -> None:
    """The child's result as files; the .json is written last (by rename), so its presence means complete."""
    if isinstance(value, Scored):
        with open(base.with_suffix(".npy"), "wb") as f:
            np.save(f, np.asarray(value.prediction), allow_pickle=False)
        doc = {"scored": {"nrmse": value.nrmse, "record": value.record}}
    else:
        doc = {"value": str(value) if isinstance(value, Path) else value, "path": isinstance(value, Path)}
    tmp = base.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc))
    os.replace(tmp, base.with_suffix(".json"))


def _read(base: Path) -> Any:
    doc = json.loads(base.with_suffix(".json").read_text())
    if "scored" in doc:
        s = doc["scored"]
        return Scored(s["nrmse"], s["record"], np.load(base.with_suffix(".npy"), allow_pickle=False))
    return Path(doc["value"]) if doc["path"] else doc["value"]


def _child(fn: Callable[[], Any], base: Path) -> None:
    # Ctrl-C reaches the whole process group: the parent alone unwinds and stops its children (SIGTERM).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        _write(fn(), base)
    except BaseException:  # the parent sees the exit code; the reason goes to stderr
        traceback.print_exc()
        os._exit(1)


class Job(Generic[T]):
    """One submitted job; :meth:`result` waits for it and reads what it left."""

    def __init__(
        self, name: str, value: Any = None, process: Any = None, base: Path | None = None, jobs: Jobs | None = None
    ) -> None:
        self.name = name  # what the job trains (for the error message)
        self.jobs = jobs  # the pool that ran it (reports it finished)
        self._value = value  # the result, once read (inline: at once)
        self.process = process  # the child, until its result is read
        self.base = base  # the child's result files, without suffix

    def result(self) -> T:
        if self.process is not None:
            self.process.join()
            if self.jobs is not None:
                self.jobs.reap()
            code, self.process = self.process.exitcode, None
            if code != 0 or self.base is None or not self.base.with_suffix(".json").is_file():
                raise ExperimentError(f"{self.name} failed in its worker process (exit code {code}; see above)")
            self._value = _read(self.base)
        return self._value


class Jobs:
    """``with Jobs(workers, tmp) as jobs: job = jobs.submit(name, fn); ...; job.result()``."""

    def __init__(self, workers: int, tmp: Path | None = None, log: Callable[[str], None] | None = None) -> None:
        self.workers = resolve_workers(workers)  # processes at a time; 1 = inline
        self._tmpdir = tempfile.TemporaryDirectory(prefix="psg-jobs-") if tmp is None else None
        self.tmp = Path(tmp) if tmp is not None else Path(self._tmpdir.name)  # where children leave results
        self.log = log  # progress: a line per finished child (the results are logged as they are read)
        self._children: list[Any] = []  # every child started and not yet reaped
        self._started: dict[Any, float] = {}  # child -> its start (perf_counter)
        self._finished = 0
        self._count = 0
        self._ctx = multiprocessing.get_context("fork") if self.workers > 1 else None

    def submit(self, name: str, fn: Callable[..., T], *args: Any, **kwargs: Any) -> Job[T]:
        """Run ``fn(*args, **kwargs)``: inline with one worker, else in a child once fewer than ``workers`` run."""
        if self._ctx is None:
            return Job(name, value=fn(*args, **kwargs))
        while True:
            self.reap()
            if len(self._children) < self.workers:
                break
            multiprocessing.connection.wait([c.sentinel for c in self._children])
        self._count += 1
        self.tmp.mkdir(parents=True, exist_ok=True)
        base = self.tmp / f"job{self._count:05d}"
        call = functools.partial(fn, *args, **kwargs)
        process = self._ctx.Process(target=_child, args=(call, base), name=name, daemon=True)
        process.start()
        self._children.append(process)
        self._started[process] = time.perf_counter()
        return Job(name, process=process, base=base, jobs=self)

    def reap(self) -> None:
        """Forget the children that ended, saying so (their results stay on disk until read)."""
        for c in [c for c in self._children if c.exitcode is not None]:
            self._children.remove(c)
            self._finished += 1
            took = time.perf_counter() - self._started.pop(c)
            if self.log is not None:
                state = "done" if c.exitcode == 0 else f"FAILED (exit code {c.exitcode})"
                self.log(f"  {c.name}: {state} in {took:.0f} s ({self._finished} of {self._count} started)")

    def __enter__(self) -> Jobs:
        return self

    def __exit__(self, *exc: Any) -> None:
        for c in self._children:
            if exc[0] is not None:
                c.terminate()  # the experiment stopped: its unfinished jobs stop with it
            c.join()
        self._children.clear()
        if self._tmpdir is not None:
            self._tmpdir.cleanup()


def resolve_workers(workers: int) -> int:
    """0 = one per CPU core this process may use (at most MAX_AUTO_WORKERS); otherwise as given (>= 1)."""
    if workers < 0:
        raise ValueError(f"workers must be >= 0, got {workers}")
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    return min(cores, MAX_AUTO_WORKERS) if workers == 0 else workers
