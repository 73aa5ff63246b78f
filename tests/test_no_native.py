"""The generative stack runs from a source tree without the native module (a GPU box has no Rust).

Each check runs in a fresh interpreter in which ``import psg._psg_io`` fails
(``sys.modules["psg._psg_io"] = None``), as it does where the extension was never built.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from psg._native import NativeModuleMissing, needs_native

REPO = Path(__file__).resolve().parents[1]
BLOCK = 'import sys; sys.modules["psg._psg_io"] = None  # as if the extension were never built\n'
# `python -m MODULE ARGS...`, with the native module blocked first.
RUN_MODULE = (
    BLOCK
    + 'import runpy; m = sys.argv[1]; sys.argv = sys.argv[1:]; runpy.run_module(m, run_name="__main__", alter_sys=True)'
)


def _python(code: str, *args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(REPO / "python"), os.environ.get("PYTHONPATH", "")]),
        "OMP_NUM_THREADS": "1",
        **(env or {}),
    }
    return subprocess.run(
        [sys.executable, "-c", code, *args], cwd=REPO, env=env, capture_output=True, text=True, timeout=240
    )


def test_train_runs_with_the_native_module_blocked(tmp_path: Path) -> None:
    run = tmp_path / "run"
    proc = _python(
        RUN_MODULE,
        "psg.train",
        "ttgan",
        "--data",
        "sines",
        "--preset",
        "tiny",
        "--iterations",
        "2",
        "--out",
        str(run),
        "--no-progress",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((run / "summary.json").read_text())
    assert summary["finished"] and summary["steps_done"] == 6
    assert (run / "checkpoints" / "last.pt").exists()


# Generation, evaluation and every kind of --data, in one blocked interpreter (one torch import).
_STACK = (
    BLOCK
    + r"""
import json, runpy, sys
from pathlib import Path

import numpy as np

tmp = Path(sys.argv[1])

def run_module(name, *args):
    sys.argv = [name, *args]
    try:
        runpy.run_module(name, run_name="__main__", alter_sys=True)
    except SystemExit as exc:
        return exc.code
    return 0

import psg.augment, psg.dataset, psg.experiment, psg.gan, psg.metrics, psg.models  # everything imports
from psg.gan import checkpoint, data, evaluate, generate, log, train  # noqa: F401
from psg.gan.data import load_windows

out = {}
out["train"] = run_module("psg.train", "timegan", "--data", "sines", "--preset", "tiny", "--iterations", "1",
                          "--out", str(tmp / "run"), "--no-progress")
out["generate_npy"] = run_module("psg.generate", str(tmp / "run"), "--n", "64", "--out", str(tmp / "syn.npy"))
out["generate_dataset"] = run_module("psg.generate", str(tmp / "run"), "--n", "8", "--out", str(tmp / "syn_ds"))
out["evaluate"] = run_module("psg.evaluate", "--real", "sines", "--synthetic", str(tmp / "syn.npy"), "--runs", "1",
                             "--disc-iterations", "3", "--pred-iterations", "3", "--json")
out["parquet_windows"] = list(load_windows(str(tmp / "syn_ds"), 4).windows.shape)  # the data set written above
out["csv_windows"] = list(load_windows(str(tmp / "table.csv"), 4).windows.shape)
out["stocks_windows"] = list(load_windows("stocks", 4).windows.shape)  # $PSG_STOCKS_CSV
out["sines_windows"] = list(load_windows("sines", 4).windows.shape)
x = np.random.default_rng(0).random((4, 6, 2))
out["jitter"] = list(psg.augment.apply("jitter", x, 0).shape)
try:
    psg.augment.apply("rgw", x, 0, psg.augment.AugmentContext(labels=np.array([0, 0, 1, 1])))
except ImportError as exc:
    out["rgw_error"] = [type(exc).__name__, str(exc)]
out["native_still_blocked"] = sys.modules["psg._psg_io"] is None
print("RESULT " + json.dumps(out))
"""
)


def test_generate_evaluate_data_and_metrics_run_with_the_native_module_blocked(tmp_path: Path) -> None:
    header = "a,b,c"
    rows = [f"{i},{np.sin(i / 3):.4f},{i % 5}" for i in range(30)]
    (tmp_path / "table.csv").write_text("\n".join([header, *rows]) + "\n")
    proc = _python(_STACK, str(tmp_path), env={"PSG_STOCKS_CSV": str(tmp_path / "table.csv")})
    assert proc.returncode == 0, proc.stderr[-3000:]
    res = json.loads(next(line for line in proc.stdout.splitlines() if line.startswith("RESULT "))[7:])
    assert [res[k] for k in ("train", "generate_npy", "generate_dataset", "evaluate")] == [0, 0, 0, 0], proc.stderr
    assert res["parquet_windows"] == [8 * (8 - 4 + 1), 4, 5]  # 8 episodes of the tiny preset's 8 steps, stride 1
    assert res["csv_windows"] == res["stocks_windows"] == [26, 4, 3]
    assert res["sines_windows"] == [10_000, 4, 5] and res["jitter"] == [4, 6, 2]
    name, message = res["rgw_error"]
    assert name == "NativeModuleMissing" and "DTW" in message and "pip install -e ." in message
    assert res["native_still_blocked"]
    scores = json.loads(next(line for line in proc.stdout.splitlines() if line.startswith("{")))
    assert 0.0 <= scores["discriminative"]["mean"] <= 0.5 and np.isfinite(scores["predictive"]["mean"])


def test_native_only_commands_name_what_to_install() -> None:
    proc = _python(RUN_MODULE, "psg.bench", "dtw", "--json")
    assert proc.returncode == 2
    assert "needs the native extension psg._psg_io" in proc.stderr and "make dev" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_needs_native_converts_only_native_import_errors(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "psg._psg_io", None)  # never built
    with pytest.raises(NativeModuleMissing, match="the widget needs the native extension psg._psg_io, which is not"):
        with needs_native("the widget"):
            from psg._psg_io import dtw  # noqa: F401
    monkeypatch.setitem(sys.modules, "psg._psg_io", types.ModuleType("psg._psg_io"))  # a build without the name
    with pytest.raises(NativeModuleMissing, match="needs a newer build"):
        with needs_native("the widget"):
            from psg._psg_io import no_such_function  # noqa: F401
    with pytest.raises(ModuleNotFoundError, match="somethingelse") as info:  # another package: left alone
        with needs_native("the widget"):
            import somethingelse  # noqa: F401
    assert not isinstance(info.value, NativeModuleMissing)
