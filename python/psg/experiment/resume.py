"""Finished runs kept on disk while an experiment runs, so that an interrupted one resumes.

``run_experiment`` opens a :class:`RunStore` under ``REPORT_DIR/.resume/`` and makes it current
(a context variable, so the experiment functions need no extra argument). Each scored condition
(one inference model on one training set and seed) is saved there as soon as it is done; the GAN
runs live there too and continue from their last checkpoint. Running the same command again
after Ctrl-C or SIGTERM skips what was finished. A run is reused only when everything it
depends on is the same: the experiment, the resolved config, the data's windows, its condition,
seed and training windows (a hash of each). The store is removed when the report is written.
"""

from __future__ import annotations

import contextlib
import contextvars
import hashlib
import json
import os
import shutil
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from .scored import Scored

WORK_DIR = ".resume"  # under REPORT_DIR
_current: contextvars.ContextVar[RunStore | None] = contextvars.ContextVar("psg_experiment_run_store", default=None)


def _digest(*parts: Any) -> str:
    h = hashlib.sha256()
    for part in parts:
        h.update(
            np.ascontiguousarray(part).tobytes()
            if isinstance(part, np.ndarray)
            else json.dumps(part, sort_keys=True, default=str).encode()
        )
        h.update(b"\0")
    return h.hexdigest()


class RunStore:
    """REPORT_DIR/.resume/: scores/ (one finished condition a file pair) and generators/ (GAN run dirs)."""

    def __init__(self, report_dir: Path, identity: str) -> None:
        self.root = Path(report_dir) / WORK_DIR
        self.identity = identity  # digest of experiment, config and data: a store of another one is discarded
        stamp = self.root / "identity"
        if self.root.exists() and (not stamp.is_file() or stamp.read_text() != identity):
            shutil.rmtree(self.root)  # runs of another config or data set: never mixed into this report
        (self.root / "scores").mkdir(parents=True, exist_ok=True)
        stamp.write_text(identity)

    @property
    def generators(self) -> Path:
        return self.root / "generators"

    def finished(self) -> int:
        return len(list((self.root / "scores").glob("*.json")))

    def scored(self, condition: str, seed: int, train_x: np.ndarray, compute: Callable[[], Any]) -> Any:
        """The condition's saved result, or ``compute()`` saved (prediction first, the record last)."""
        key = _digest(condition, seed, train_x)[:24]
        record_path, pred_path = self.root / "scores" / f"{key}.json", self.root / "scores" / f"{key}.npy"
        if record_path.is_file() and pred_path.is_file():
            saved = json.loads(record_path.read_text())
            return Scored(saved["nrmse"], saved["record"], np.load(pred_path, allow_pickle=False))
        result = compute()
        tmp = pred_path.with_name(f".{key}.npy.tmp")
        with open(tmp, "wb") as f:
            np.save(f, np.asarray(result.prediction), allow_pickle=False)
        os.replace(tmp, pred_path)
        tmp = record_path.with_name(f".{key}.json.tmp")
        tmp.write_text(json.dumps({"nrmse": result.nrmse, "record": result.record}))
        os.replace(tmp, record_path)
        return result

    def remove(self) -> None:
        shutil.rmtree(self.root, ignore_errors=True)


@contextlib.contextmanager
def run_store(report_dir: Path, experiment: str, cfg: Any, test_x: np.ndarray) -> Iterator[RunStore]:
    identity = {k: v for k, v in cfg.to_dict().items() if k != "workers"}  # results do not depend on it
    store = RunStore(report_dir, _digest(experiment, identity, test_x))
    token = _current.set(store)
    try:
        yield store
    finally:
        _current.reset(token)


def current() -> RunStore | None:
    """The store of the experiment running now, if any."""
    return _current.get()


def scored(condition: str, seed: int, train_x: np.ndarray, compute: Callable[[], Any]) -> Any:
    """Through the current store, if an experiment opened one; else just ``compute()``."""
    store = _current.get()
    return compute() if store is None else store.scored(condition, seed, train_x, compute)
