"""The body of ``scripts/gpu-check.sh``: prove the GPU path in a few minutes, from a plain source tree.

Steps, one output line each, then one JSON line (also written to ``gpu-check.json``):

1. environment: python, torch, the device, whether the native module loads (it is not needed);
2. cuda tests: ``pytest -m cuda tests/test_cuda.py`` (where pytest is missing: the same checks, called
   directly); they skip without CUDA;
3. bench: steps/s of each model per phase (``psg.bench gan``) at its paper preset (``--device cpu``: tiny);
4. quality run: TTGAN on Sines (``--budget-minutes`` when ``psg.train`` has it, else a fixed iteration
   count sized from the measured rates), then generate, then the discriminative / predictive scores
   (reduced protocol: 1 run, fewer iterations: a smoke figure, not the paper's);
5. projection: wall time of a full run of each preset from the measured rates, against the targets.

Every step has a slice of the ``--minutes`` budget and is cut off (SIGALRM) at the end of its slice, so
the whole check ends within the budget. Work and logs go to ``$OUT/gpu-check`` (else
``gpu-check-out/`` in the repository, git-ignored); each run first clears what the previous one left.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import platform
import shutil
import signal
import subprocess
import sys
import time
import traceback
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, Callable, Iterator

REPO = Path(__file__).resolve().parents[1]
MODELS = ("timegan", "ttgan", "cttgan")
TARGET_MINUTES = {"timegan": 15.0, "ttgan": 10.0}  # issue 14: full paper preset on one H100
PAPER_FEATURES = 99  # the paper's data: 99 features per step
# Cumulative share of the budget by which each step must end (later steps inherit any time left over).
# On the CPU the steps are tiny and the imports dominate; on a GPU the bench and the quality run do.
SCHEDULES = {
    "cuda": {"environment": 0.15, "cuda_tests": 0.40, "bench": 0.62, "train": 0.78, "generate": 0.82, "evaluate": 0.93},
    "cpu": {"environment": 0.70, "cuda_tests": 0.74, "bench": 0.81, "train": 0.89, "generate": 0.92, "evaluate": 0.95},
}
STEPS = tuple(SCHEDULES["cuda"])
# What the quick steps run at, per device.
SIZES = {
    "cuda": dict(bench=["--presets", "paper", "--paper-steps", "10", "--features", str(PAPER_FEATURES)],
                 preset="ttgan-paper", n_generate=1000, disc_iterations=1000, pred_iterations=2000),
    "cpu": dict(bench=["--presets", "tiny", "--steps", "2", "--features", "5"],
                preset="tiny", n_generate=100, disc_iterations=10, pred_iterations=10),
}


class StepTimeout(BaseException):
    """A step ran past its slice of the budget (BaseException: no `except Exception` in psg swallows it)."""


@contextlib.contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """Raise StepTimeout in the block after ``seconds``; nests (an outer limit keeps counting)."""
    outer_left, _ = signal.getitimer(signal.ITIMER_REAL)
    seconds = max(min(seconds, outer_left) if outer_left else seconds, 0.05)

    def expire(signum: int, frame: Any) -> None:
        raise StepTimeout(f"cut off after its {seconds:.0f} s slice of the budget")

    start = time.monotonic()
    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        if outer_left:  # give the enclosing limit what it has left (at least a moment, so it still fires)
            signal.setitimer(signal.ITIMER_REAL, max(outer_left - (time.monotonic() - start), 0.01))


class Check:
    """The schedule, the per-step records and the report."""

    def __init__(self, device: str, minutes: float, root: Path, t0: float):
        self.device, self.minutes, self.root, self.t0 = device, minutes, root, t0
        self.logs, self.work = root / "logs", root / "work"
        self.steps: dict[str, dict[str, Any]] = {}
        self.report: dict[str, Any] = {}

    def elapsed(self) -> float:
        return time.time() - self.t0

    def slice_s(self, name: str) -> float:
        return SCHEDULES[self.device][name] * self.minutes * 60 - self.elapsed()

    def step(self, name: str, title: str, body: Callable[[], str]) -> bool:
        """Run one step inside its time slice, log it, print its line; True if it succeeded."""
        start, limit = time.time(), self.slice_s(name)
        n = STEPS.index(name) + 1
        status, note = "ok", ""
        if limit < 1.0:
            status, note = "skipped", "no time left in the budget"
        else:
            try:
                with time_limit(limit):
                    note = body()
            except StepTimeout as exc:
                status, note = "timeout", str(exc)
            except Exception as exc:  # a failed step is reported, and the later steps still run
                status, note = "failed", f"{type(exc).__name__}: {exc}".strip()[:600]
                (self.logs / f"{name}.error.txt").write_text(traceback.format_exc())
        wall = time.time() - start
        self.steps[name] = {"status": status, "wall_s": round(wall, 2), "note": note}
        print(f"[{n}/{len(STEPS)}] {title}: {status}: {note} ({wall:.1f} s)", flush=True)
        return status == "ok"


@contextlib.contextmanager
def captured(log: Path) -> Iterator[io.StringIO]:
    """stdout into a buffer (returned) and stderr into ``log``, both kept in the log."""
    buf = io.StringIO()
    with log.open("w") as err, contextlib.redirect_stdout(buf), contextlib.redirect_stderr(err):
        try:
            yield buf
        finally:
            err.write("\n--- stdout ---\n" + buf.getvalue())


def call_main(main: Callable[[list[str]], int], argv: list[str], log: Path) -> str:
    """Run a psg command's ``main(argv)`` in this process (one torch import for the whole check)."""
    import torch

    threads = torch.get_num_threads()
    try:
        with captured(log) as out:
            try:
                rc = main(argv)
            except SystemExit as exc:  # argparse
                rc = exc.code if isinstance(exc.code, int) else 2
    finally:
        torch.set_num_threads(threads)  # bench sets its own thread count
        if torch.cuda.is_available():
            torch.cuda.empty_cache()
    if rc:
        tail = log.read_text()[-400:].strip().replace("\n", " | ")
        raise RuntimeError(f"{' '.join(argv[:3])}... exited {rc}: {tail}")
    return out.getvalue()


# --- the steps -----------------------------------------------------------------------------------
def environment(check: Check) -> str:
    import torch

    from psg._native import native_available
    from psg.gan.cli import main as train_main

    cuda = torch.cuda.is_available()
    env: dict[str, Any] = {
        "python": platform.python_version(), "torch": torch.__version__, "cuda_available": cuda,
        "cuda_version": torch.version.cuda, "cpu_count": os.cpu_count(), "native_module": native_available(),
        "device_name": torch.cuda.get_device_name(0) if cuda else (platform.processor() or platform.machine())}
    check.report["environment"] = env  # kept even if the warm-up below is cut off
    if check.device == "cuda" and not cuda:
        raise RuntimeError("--device cuda, but torch sees no CUDA device (torch.cuda.is_available() is False)")
    help_text = io.StringIO()
    with contextlib.redirect_stdout(help_text), contextlib.suppress(SystemExit):
        train_main(["--help"])
    env["train_has_budget_minutes"] = "--budget-minutes" in help_text.getvalue()
    warm_up(check.device)
    native = "present" if env["native_module"] else "absent (not needed)"
    return (f"python {env['python']}, torch {env['torch']}, {env['device_name']}, native module {native}, "
            f"--budget-minutes {'available' if env['train_has_budget_minutes'] else 'not available'}")


def warm_up(device: str) -> None:
    """Import every module the later steps use and run one tiny step of each phase on the device.

    A step cut off inside a first-time import (torch loads parts of itself lazily, e.g. on the first
    optimiser step) would leave a half-imported module behind for every later step; after this, the
    timed steps import nothing new. It also creates the CUDA context here, not inside a timing.
    """
    import numpy as np

    import psg.bench.gan  # noqa: F401
    import psg.gan.evaluate  # noqa: F401
    import psg.gan.generate  # noqa: F401
    from psg.gan.data import WindowSet
    from psg.gan.train import Trainer, make_config

    for model in ("timegan", "ttgan"):
        cfg = make_config(model, "tiny", data="memory", out="", device=device, iterations=1, checkpoint_every=0)
        data = WindowSet(np.random.default_rng(0).random((32, cfg.seq_len, 3), dtype=np.float32), ["a", "b", "c"],
                         source="warm-up")
        trainer = Trainer(cfg, data)
        for _ in range(3):
            trainer.step()


def start_cuda_tests(check: Check) -> subprocess.Popen[bytes] | None:
    """Launch ``pytest -m cuda`` (None where pytest is not installed: the checks then run in-process)."""
    import importlib.util

    if importlib.util.find_spec("pytest") is None:
        return None
    cmd = [sys.executable, "-m", "pytest", "-m", "cuda", "tests/test_cuda.py", "-q", "-rs", "-p", "no:cacheprovider",
           f"--junitxml={check.logs / 'cuda_tests.xml'}", f"--basetemp={check.work / 'pytest'}"]
    if importlib.util.find_spec("pytest_timeout") is None:  # pyproject's `timeout` key is then unknown
        cmd += ["-W", "ignore::pytest.PytestConfigWarning"]
    log = (check.logs / "cuda_tests.log").open("w")
    return subprocess.Popen(cmd, cwd=REPO, stdout=log, stderr=subprocess.STDOUT)


def cuda_tests(check: Check, proc: subprocess.Popen[bytes] | None) -> str:
    """The result of ``pytest -m cuda``, or of the same check functions called here where pytest is missing."""
    log, xml = check.logs / "cuda_tests.log", check.logs / "cuda_tests.xml"
    if proc is not None:
        try:
            rc = proc.wait(timeout=max(1.0, check.slice_s("cuda_tests") - 1))
        except subprocess.TimeoutExpired:
            raise StepTimeout(f"pytest did not finish within the step's slice of the budget; see {log}") from None
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        if not xml.exists():
            raise RuntimeError(f"pytest exited {rc} without a report; see {log}")
        suite = ET.parse(xml).getroot().find("testsuite")
        assert suite is not None
        counts = {k: int(suite.get(k, 0)) for k in ("tests", "failures", "errors", "skipped")}
        result = {"runner": "pytest", "passed": counts["tests"] - counts["failures"] - counts["errors"] - counts["skipped"],
                  "failed": counts["failures"] + counts["errors"], "skipped": counts["skipped"], "exit_code": rc}
    else:
        result = direct_device_checks(check, log)
    check.report["cuda_tests"] = result
    summary = f"{result['passed']} passed, {result['failed']} failed, {result['skipped']} skipped ({result['runner']})"
    if result["failed"] or result.get("exit_code", 0) not in (0, 5):
        raise RuntimeError(f"{summary}; see {log}")
    if check.device == "cuda" and result["passed"] == 0:
        raise RuntimeError(f"{summary}: no CUDA test ran; see {log}")
    return summary + ("" if result["passed"] or check.device == "cuda" else ": they need CUDA")


def direct_device_checks(check: Check, log: Path) -> dict[str, Any]:
    import torch

    sys.path.insert(0, str(REPO / "tests"))
    from _device_checks import CHECKS

    result: dict[str, Any] = {"runner": "direct (pytest is not installed)", "passed": 0, "failed": 0, "skipped": 0, "checks": {}}
    with log.open("w") as f:
        for name, fn in CHECKS.items():
            if not torch.cuda.is_available():
                result["skipped"] += 1
                result["checks"][name] = "skipped: no CUDA device"
                continue
            scratch = check.work / "device_checks" / name
            scratch.mkdir(parents=True, exist_ok=True)
            try:
                result["checks"][name] = "passed: " + fn(scratch, "cuda")
                result["passed"] += 1
            except Exception as exc:
                result["checks"][name] = f"failed: {type(exc).__name__}: {exc}"[:600]
                result["failed"] += 1
                f.write(traceback.format_exc())
            f.write(f"{name}: {result['checks'][name]}\n")
    return result


def bench(check: Check) -> str:
    from psg.bench.gan import main as bench_main

    sizes = SIZES[check.device]
    check.report["bench"] = {}
    failed, cut = [], []
    for i, model in enumerate(MODELS):  # one model at a time, each with its share of the step's slice
        share = check.slice_s("bench") / (len(MODELS) - i)
        argv = ["--json", "--models", model, "--device", check.device, "--threads", "1", *sizes["bench"]]
        try:
            with time_limit(share):
                res = json.loads(call_main(bench_main, argv, check.logs / f"bench_{model}.log"))[model]
            check.report["bench"][model] = next(iter(res.values()))
        except StepTimeout:
            cut.append(model)
        except Exception as exc:
            failed.append(f"{model}: {type(exc).__name__}: {exc}"[:300])
    rates = ", ".join(f"{m} {r['preset']} " + "/".join(f"{r[f'{ph}_steps_per_s']:.1f}" for ph in
                      ("embedding", "supervised", "joint")) for m, r in check.report["bench"].items())
    measured = f" (measured: {rates})" if rates else ""
    if failed:
        raise RuntimeError("; ".join(failed) + (f"; cut off: {', '.join(cut)}" if cut else "") + measured)
    if cut:
        raise StepTimeout(f"cut off at its share of the budget: {', '.join(cut)}{measured}")
    return f"steps/s embedding/supervised/joint: {rates}"


def quality_iterations(check: Check, budget_s: float) -> int:
    """Iterations per phase of the quick TTGAN run that fit ``budget_s`` at the measured TTGAN rates."""
    r = check.report.get("bench", {}).get("ttgan")
    if check.device == "cpu" or not r:
        return 5 if check.device == "cpu" else 100
    s_per_iteration = sum(1.0 / r[f"{ph}_steps_per_s"] for ph in ("embedding", "supervised", "joint"))
    return int(min(r["iterations_per_phase"], max(10, 0.8 * budget_s / s_per_iteration)))


def train(check: Check) -> str:
    from psg.gan.cli import main as train_main

    sizes, run = SIZES[check.device], check.work / "quality_run"
    budget_s = check.slice_s("train") - 10  # room for loading sines and the final checkpoint
    argv = ["ttgan", "--data", "sines", "--preset", sizes["preset"], "--device", check.device, "--out", str(run),
            "--no-progress", "--checkpoint-every", "0"]
    budget_min = math.floor(budget_s / 60 * 100) / 100  # minutes, rounded down to 0.01
    if check.report["environment"]["train_has_budget_minutes"] and budget_min >= 0.01:
        how = f"--budget-minutes {budget_min}"
        extra = ["--budget-minutes", f"{budget_min}"]
        if check.device == "cpu":  # tiny: a few iterations are the point, the budget only bounds them
            how += " --iterations 5"
            extra += ["--iterations", "5"]
    else:
        iterations = quality_iterations(check, budget_s)
        how = f"--iterations {iterations} (no --budget-minutes in psg.train)"
        extra = ["--iterations", str(iterations)]
    call_main(train_main, argv + extra, check.logs / "train.log")
    summary = json.loads((run / "summary.json").read_text())
    check.report["quality"] = {"model": "ttgan", "data": "sines", "preset": sizes["preset"], "how": how,
                               "steps_done": summary["steps_done"], "total_steps": summary["total_steps"],
                               "train_steps_per_s": summary["steps_per_s"], "train_wall_s": summary["wall_s_this_call"]}
    return (f"TTGAN {sizes['preset']} on sines, {how}: {summary['steps_done']} of {summary['total_steps']} steps "
            f"at {summary['steps_per_s']:.1f} steps/s")


def generate(check: Check) -> str:
    from psg.gan.generate import main as generate_main

    n, out = SIZES[check.device]["n_generate"], check.work / "synthetic.npy"
    call_main(generate_main, [str(check.work / "quality_run"), "--n", str(n), "--device", check.device,
                              "--out", str(out)], check.logs / "generate.log")
    check.report["quality"]["synthetic"] = str(out)
    return f"{n} windows -> {out}"


def evaluate(check: Check) -> str:
    from psg.gan.evaluate import main as evaluate_main

    sizes = SIZES[check.device]
    argv = ["--real", "sines", "--synthetic", str(check.work / "synthetic.npy"), "--runs", "1", "--json",
            "--disc-iterations", str(sizes["disc_iterations"]), "--pred-iterations", str(sizes["pred_iterations"])]
    res = json.loads(call_main(evaluate_main, argv, check.logs / "evaluate.log"))
    q = check.report["quality"]
    q["discriminative"], q["predictive"] = res["discriminative"]["mean"], res["predictive"]["mean"]
    q["protocol"] = (f"reduced: 1 run, discriminator {sizes['disc_iterations']} / predictor "
                     f"{sizes['pred_iterations']} iterations (paper: 5 runs, 2000 / 5000)")
    return f"discriminative {q['discriminative']:.3f}, predictive {q['predictive']:.3f} ({q['protocol']})"


def projection(check: Check) -> dict[str, Any]:
    """Wall time of a full run (3 phases x iterations) of each measured preset, from its measured rates."""
    out = {}
    for model, r in check.report.get("bench", {}).items():
        phase_min = {ph: r["iterations_per_phase"] / r[f"{ph}_steps_per_s"] / 60 for ph in ("embedding", "supervised", "joint")}
        total = sum(phase_min.values())
        target = TARGET_MINUTES.get(model) if r["preset"].endswith("-paper") and check.device == "cuda" else None
        out[model] = {"preset": r["preset"], "iterations_per_phase": r["iterations_per_phase"],
                      "batch_size": r["batch_size"], "seq_len": r["seq_len"], "features": r["features"],
                      "phase_minutes": {k: round(v, 3) for k, v in phase_min.items()}, "minutes": round(total, 3),
                      "target_minutes": target, "meets_target": None if target is None else total <= target}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="scripts/gpu-check.sh", description=__doc__.split("\n\n")[0])
    p.add_argument("--device", choices=("cuda", "cpu"), default="cuda")
    p.add_argument("--minutes", type=float, default=6.0, help="the whole check ends within this (default 6)")
    a = p.parse_args(argv)
    if a.minutes <= 0:
        p.error("--minutes must be positive")
    t0 = float(os.environ.get("GPU_CHECK_T0") or time.time())  # the wrapper's start, so its time counts too
    os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO / "python"), os.environ.get("PYTHONPATH")]))
    sys.path.insert(0, str(REPO / "python"))  # a plain source tree: nothing installed
    root = Path(os.environ["OUT"]) / "gpu-check" if os.environ.get("OUT") else REPO / "gpu-check-out"
    for stale in (root / "work", root / "logs"):  # idempotent: nothing of the previous run is reused
        shutil.rmtree(stale, ignore_errors=True)
    (root / "logs").mkdir(parents=True)
    (root / "work").mkdir()
    check = Check(a.device, a.minutes, root, t0)
    print(f"gpu-check: --device {a.device} --minutes {a.minutes:g}; logs and JSON in {root}", flush=True)
    # On the CPU the CUDA tests only skip, so they start now, beside the other steps; on a GPU they
    # run alone, so that they do not disturb the timings.
    early = start_cuda_tests(check) if a.device == "cpu" else None
    import torch  # noqa: F401  (outside any time limit: a cut-off inside torch's own import would break it)

    if check.step("environment", "environment", lambda: environment(check)):
        check.step("cuda_tests", "cuda tests (pytest -m cuda)",
                   lambda: cuda_tests(check, early if a.device == "cpu" else start_cuda_tests(check)))
        check.step("bench", f"bench gan ({'paper presets' if a.device == 'cuda' else 'tiny'}, per phase)",
                   lambda: bench(check))
        if check.step("train", "quality run: train", lambda: train(check)) and \
                check.step("generate", "quality run: generate", lambda: generate(check)):
            check.step("evaluate", "quality run: scores", lambda: evaluate(check))
    check.report["projection"] = proj = projection(check)
    if proj:
        print("projection: " + "; ".join(f"{m} {v['preset']} {v['minutes']:.1f} min"
                                         + ("" if v["target_minutes"] is None else
                                            f" (target {v['target_minutes']:g}: {'met' if v['meets_target'] else 'MISSED'})")
                                         for m, v in proj.items()), flush=True)
    wall = check.elapsed()
    ok = len(check.steps) == len(STEPS) and all(s["status"] == "ok" for s in check.steps.values())
    report = {"gpu_check": 1, "ok": ok and wall <= a.minutes * 60, "device": a.device, "minutes": a.minutes,
              "wall_s": round(wall, 1), "within_budget": wall <= a.minutes * 60, "steps": check.steps,
              **check.report, "out_dir": str(root),
              "measured_on": check.report.get("environment", {}).get("device_name")}
    if early is not None and early.poll() is None:  # the environment failed before its result was read
        early.kill()
        early.wait()
    line = json.dumps(report)
    (root / "gpu-check.json").write_text(line + "\n")
    print(line, flush=True)
    return 0 if report["ok"] else 1


if __name__ == "__main__":
    status = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)  # skip torch's teardown (seconds on a busy machine): the report is out, every file closed
