"""Seeds side by side (``--best-of K``): real child processes, the pick, load_run on the parent, kill -9."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from _models_util import labelled_levels
from psg.gan import best_of, cli
from psg.gan import train as T
from psg.gan.checkpoint import CheckpointError
from psg.gan.generate import LabelError, MixedGenerator, TrainedGenerator, load_run
from psg.gan.generate import main as main_generate


def _cfg(out: Path, **kw: Any) -> T.TrainConfig:
    values: dict[str, Any] = dict(
        data="sines", out=str(out), iterations=30, holdout=0.1, quality_every=5, checkpoint_every=0, log_every=5
    )
    return T.make_config("ttgan", "tiny", **{**values, **kw})


def test_best_of_trains_each_seed_as_psg_train_would_and_keeps_the_lowest_score(tmp_path: Path) -> None:
    out = tmp_path / "b"
    chosen = best_of.train_best_of(_cfg(out, seed=3), 2, progress=False)
    record = json.loads((out / best_of.RECORD).read_text())
    cands = {c["seed"]: c for c in record["candidates"]}
    assert sorted(cands) == [3, 4] and all(c["status"] == "done" for c in cands.values())
    scores = {s: c["best_score"] for s, c in cands.items()}
    assert scores[3] != scores[4]  # otherwise the pick below would prove nothing
    low = min(scores, key=scores.__getitem__)
    assert chosen == out / f"seed-{low}" and record["chosen"] == f"seed-{low}"
    for s in (3, 4):  # one thread each of the tiny preset's one: at least one
        assert json.loads((out / f"seed-{s}" / "config.json").read_text())["threads"] == 1
    # A candidate is exactly `psg.train --seed 4`: the same run in this process gives the same best score.
    alone = T.train(_cfg(tmp_path / "alone", seed=4), progress=False)
    assert json.loads((alone / "summary.json").read_text())["best_score"] == pytest.approx(scores[4], rel=1e-6)
    # The parent directory stands for the chosen run.
    via_parent, direct = load_run(out), load_run(chosen)
    for a, b in zip(via_parent.model.state_dict().values(), direct.model.state_dict().values()):
        assert torch.equal(a, b)


def test_a_killed_candidate_is_named_the_other_kept_and_resume_finishes_the_pick(tmp_path: Path) -> None:
    out = tmp_path / "k"
    # 600 steps each, a checkpoint every 50: seed 1 is killed after its first, long before its end.
    cfg = _cfg(out, iterations=200, quality_every=50, checkpoint_every=50, log_every=10)
    errors: list[BaseException] = []

    def body() -> None:
        try:
            best_of.train_best_of(cfg, 2, progress=False)
        except BaseException as exc:  # noqa: BLE001 - asserted below
            errors.append(exc)

    worker = threading.Thread(target=body)
    worker.start()
    victim = out / "seed-1" / "checkpoints" / "last.pt"
    deadline = time.monotonic() + 120
    while not (victim.exists() and (out / best_of.RECORD).exists()) and time.monotonic() < deadline:
        time.sleep(0.05)  # polling for a file, not timing the test: the loop ends when it appears
    assert victim.exists(), "seed 1 saved no checkpoint"
    pid = next(c["pid"] for c in json.loads((out / best_of.RECORD).read_text())["candidates"] if c["seed"] == 1)
    os.kill(pid, signal.SIGKILL)
    worker.join(timeout=300)
    assert not worker.is_alive()
    assert len(errors) == 1 and isinstance(errors[0], best_of.CandidateFailed)
    assert "seed 1" in str(errors[0]) and "exit code -9" in str(errors[0]) and "seed 0" not in str(errors[0])
    record = json.loads((out / best_of.RECORD).read_text())
    assert record["chosen"] is None
    assert json.loads((out / "seed-0" / "summary.json").read_text())["best_score"] is not None  # seed 0 finished
    with pytest.raises(CheckpointError, match="no pick yet"):
        load_run(out)
    chosen = best_of.resume_best_of(out, progress=False)  # seed 1 goes on from its last checkpoint
    record = json.loads((out / best_of.RECORD).read_text())
    assert [c["status"] for c in record["candidates"]] == ["done", "done"]
    low = min(record["candidates"], key=lambda c: c["best_score"])
    assert chosen == out / low["run"]
    assert json.loads((out / "seed-1" / "summary.json").read_text())["steps"]["joint"] == 200


def test_best_of_refuses_what_it_cannot_pick_from(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="at least 2"):
        best_of.train_best_of(_cfg(tmp_path / "one"), 1)
    with pytest.raises(ValueError, match="holdout"):
        best_of.train_best_of(_cfg(tmp_path / "no_split", holdout=0.0), 2)
    (tmp_path / "taken" / "seed-0").mkdir(parents=True)
    with pytest.raises(FileExistsError, match="--resume"):
        best_of.train_best_of(_cfg(tmp_path / "taken"), 2)
    assert (
        cli.main(["ttgan", "--data", "sines", "--preset", "tiny", "--out", str(tmp_path / "c"), "--best-of", "2"]) == 2
    )


def test_ctrl_c_reaches_every_candidate_once_and_resume_continues_them(tmp_path: Path) -> None:

    out = tmp_path / "i"
    # 600 steps each (the budget only turns on the held-out split), a checkpoint every 50
    train_args = ["ttgan", "--data", "sines", "--preset", "tiny", "--iterations", "200", "--budget-minutes", "30"]
    cmd = [sys.executable, "-m", "psg.train", *train_args]
    cmd += ["--checkpoint-every", "50", "--best-of", "2", "--no-progress", "--out", str(out)]
    parent = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    firsts = [out / f"seed-{s}" / "checkpoints" / "last.pt" for s in (0, 1)]
    deadline = time.monotonic() + 120
    while not all(f.exists() for f in firsts) and time.monotonic() < deadline and parent.poll() is None:
        time.sleep(0.05)  # polling for the files, not timing the test
    assert all(f.exists() for f in firsts), "the candidates saved no checkpoint"
    parent.send_signal(signal.SIGINT)  # to the parent only: the candidates have their own process group
    _, err = parent.communicate(timeout=120)
    assert parent.returncode == 130, err
    assert "stopped by SIGINT" in err and f"--resume {out}" in err
    record = json.loads((out / best_of.RECORD).read_text())
    assert [c["status"] for c in record["candidates"]] == ["interrupted", "interrupted"] and record["chosen"] is None
    resumed = subprocess.run([sys.executable, "-m", "psg.train", "--resume", str(out), "--no-progress"],
                             capture_output=True, text=True, timeout=300)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    record = json.loads((out / best_of.RECORD).read_text())
    assert [c["status"] for c in record["candidates"]] == ["done", "done"]
    assert resumed.stdout.strip() == str(out / record["chosen"])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG and /proc are Linux's")
def test_a_parent_killed_by_sigkill_stops_its_candidates_and_resume_goes_on(tmp_path: Path) -> None:

    out = tmp_path / "p"
    # 600 steps each (the budget only turns on the held-out split), a checkpoint every 50
    train_args = ["ttgan", "--data", "sines", "--preset", "tiny", "--iterations", "200", "--budget-minutes", "30"]
    cmd = [sys.executable, "-m", "psg.train", *train_args]
    cmd += ["--checkpoint-every", "50", "--best-of", "2", "--no-progress", "--out", str(out)]
    parent = subprocess.Popen(cmd, stderr=subprocess.DEVNULL)
    firsts = [out / f"seed-{s}" / "checkpoints" / "last.pt" for s in (0, 1)]
    deadline = time.monotonic() + 120
    while not all(f.exists() for f in firsts) and time.monotonic() < deadline and parent.poll() is None:
        time.sleep(0.05)  # polling for the files, not timing the test
    assert all(f.exists() for f in firsts), "the candidates saved no checkpoint"
    pids = [c["pid"] for c in json.loads((out / best_of.RECORD).read_text())["candidates"]]
    parent.kill()
    parent.wait(timeout=60)

    def alive(pid: int) -> bool:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return Path(f"/proc/{pid}/stat").is_file() and Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"

    deadline = time.monotonic() + 60
    while any(alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)  # waiting for the candidates to stop, however long their last step takes
    assert not any(alive(p) for p in pids), "a candidate outlived its parent"
    resumed = subprocess.run([sys.executable, "-m", "psg.train", "--resume", str(out), "--no-progress"],
                             capture_output=True, text=True, timeout=300)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    record = json.loads((out / best_of.RECORD).read_text())
    assert [c["status"] for c in record["candidates"]] == ["done", "done"]


def test_mix_samples_every_candidate_alike_and_the_choice_can_be_overridden(tmp_path: Path) -> None:
    out = tmp_path / "m"
    chosen = best_of.train_best_of(_cfg(out, seed=3), 2, mix=True, progress=False)
    record = json.loads((out / best_of.RECORD).read_text())
    assert record["mix"] is True and chosen == out / record["chosen"]  # the best is still named
    gen = load_run(out)
    assert isinstance(gen, MixedGenerator) and gen.config["seed"] == 3
    windows, ids = gen.sample_labelled(7, seed=11)
    assert windows.shape == (7, 8, 5) and ids is None
    # Window i comes from candidate i % 2, candidate j sampled with seed 11 + j as it would be alone.
    np.testing.assert_array_equal(windows[0::2], load_run(out / "seed-3").sample_labelled(4, seed=11)[0])
    np.testing.assert_array_equal(windows[1::2], load_run(out / "seed-4").sample_labelled(3, seed=12)[0])
    np.testing.assert_array_equal(gen.sample_labelled(1, seed=11)[0], windows[:1])  # n < K: the first only
    picked = load_run(out, mix=False)  # the run's own choice overridden: the chosen candidate alone
    assert isinstance(picked, TrainedGenerator)
    for a, b in zip(picked.model.state_dict().values(), load_run(chosen).model.state_dict().values()):
        assert torch.equal(a, b)
    assert main_generate([str(out), "--n", "5", "--out", str(tmp_path / "syn.npy")]) == 0
    assert np.load(tmp_path / "syn.npy").shape == (5, 8, 5)


def test_a_best_of_run_trained_without_mix_can_be_mixed_and_labels_are_split_by_window(tmp_path: Path) -> None:
    runs = []
    for seed in (0, 1):
        cfg = T.make_config("cttgan", "tiny", data="memory", out=str(tmp_path / f"c{seed}"), iterations=1, seq_len=6)
        runs.append(T.train(replace(cfg, seed=seed), data=labelled_levels(n=40), progress=False))
    mixed = MixedGenerator([load_run(r) for r in runs])
    _, ids = mixed.sample_labelled(5, ["high", 0, "1", "low", "high"])
    assert ids.tolist() == [1, 0, 1, 0, 1]  # each window keeps the label asked for it
    with pytest.raises(LabelError, match="3 labels for 5 windows"):
        mixed.sample_labelled(5, ["high", "low", "high"])
    out = tmp_path / "b"
    best_of.train_best_of(_cfg(out), 2, progress=False)
    assert isinstance(load_run(out), TrainedGenerator) and isinstance(load_run(out, mix=True), MixedGenerator)
    assert best_of.sampled_runs(tmp_path / "c0") is None  # a single run is no best-of run
    with pytest.raises(SystemExit):  # --mix without --best-of: a usage error
        cli.main(["ttgan", "--data", "sines", "--preset", "tiny", "--out", str(tmp_path / "x"), "--mix"])
    assert not (tmp_path / "x").exists()
