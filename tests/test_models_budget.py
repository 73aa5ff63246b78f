"""Training that stops at quality: the wall-time budget, held-out early stop, best.pt, and resuming it."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from psg.gan import checkpoint
from psg.gan import train as T
from psg.gan.data import load_windows
from psg.gan.generate import load_run


def _rows(run_dir: Path) -> list[dict[str, str]]:
    with (run_dir / "losses.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def test_budget_stops_every_phase_within_the_budget(tmp_path: Path) -> None:
    minutes = 0.05  # 3 s; the iterations alone would take hours
    cfg = T.make_config(
        "ttgan",
        "tiny",
        data="sines",
        out=str(tmp_path / "b"),
        iterations=10**7,
        budget_minutes=minutes,
        quality_every=20,
        checkpoint_every=0,
        log_every=50,
    )
    run = T.train(cfg, progress=False)
    summary = json.loads((run / "summary.json").read_text())
    assert summary["stopped"] == {"embedding": "budget", "supervised": "budget", "joint": "budget"}
    assert all(n > 0 for n in summary["steps"].values())
    # A step in flight at the deadline is finished, scored, then the run saves and stops: the budget plus
    # at most one step, the quality scores and the final save - on any machine, however loaded.
    # Setup (loading, building) counts in the budget; on a loaded machine it can exceed 3 s alone, and then
    # each phase still takes its one step.
    t = summary["time_s"]
    bound = max(60 * minutes, t["setup"]) + 3 * summary["longest_step_s"] + t["quality"] + 1.0
    assert summary["wall_s_this_call"] <= bound
    assert summary["elapsed_s"] >= 60 * minutes  # it used the budget rather than stopping early
    assert summary["best_step"] is not None and (run / "checkpoints" / "best.pt").exists()


def test_plateau_ends_the_first_phases_early(tmp_path: Path) -> None:
    # lr ~ 0: the held-out loss cannot improve, so each phase ends after 1 + patience checks (step 6).
    cfg = T.make_config(
        "timegan",
        "tiny",
        data="sines",
        out=str(tmp_path / "p"),
        iterations=400,
        holdout=0.1,
        early_stop=True,
        val_every=2,
        patience=2,
        checkpoint_every=0,
        lr=1e-12,
    )
    run = T.train(cfg, stop_at=15, progress=False)
    summary = json.loads((run / "summary.json").read_text())
    assert summary["stopped"] == {"embedding": "plateau", "supervised": "plateau", "joint": ""}
    assert summary["steps"] == {"embedding": 6, "supervised": 6, "joint": 3}
    vals = [r["val"] for r in _rows(run) if r["phase"] == "embedding" and r["val"]]
    assert len(vals) == 3


def _quality_cfg(out: Path, **kw) -> T.TrainConfig:
    return T.make_config(
        "timegan",
        "tiny",
        data="sines",
        out=str(out),
        iterations=12,
        holdout=0.2,
        quality_every=2,
        checkpoint_every=0,
        **kw,
    )


def test_best_checkpoint_holds_the_best_score_and_survives_resume(tmp_path: Path) -> None:
    full = T.train(_quality_cfg(tmp_path / "full"), progress=False)
    scores = {int(r["step"]): float(r["quality"]) for r in _rows(full) if r["quality"]}
    assert len(scores) == 6 and len(set(scores.values())) > 1
    best_step = min(scores, key=scores.get)
    summary = json.loads((full / "summary.json").read_text())
    assert summary["best_step"] == best_step and summary["best_score"] == pytest.approx(scores[best_step])
    best = checkpoint.load(full / "checkpoints" / "best.pt")
    assert best["step"] == best_step and best["train_state"]["best_score"] == pytest.approx(scores[best_step])
    # The saved model really scores that: rebuild the trainer and score best.pt's weights.
    tr = T.Trainer(_quality_cfg(tmp_path / "x"), load_windows("sines", 8))
    tr.model.load_state_dict(best["model"])
    assert tr.quality() == pytest.approx(scores[best_step], rel=1e-6)
    assert load_run(full).config["model"] == "timegan"

    # Interrupted after the best step (inside the joint phase) and resumed: the same best is kept.
    part = T.train(_quality_cfg(tmp_path / "part"), stop_at=best_step + 2, progress=False)
    T.resume(part, progress=False)
    resumed = json.loads((part / "summary.json").read_text())
    assert (resumed["best_step"], resumed["best_score"]) == (summary["best_step"], summary["best_score"])
    a = checkpoint.load(part / "checkpoints" / "best.pt")["model"]
    assert all(torch.equal(a[k], best["model"][k]) for k in a)


def test_scores_from_the_first_share_of_the_joint_phase_are_logged_but_never_kept(tmp_path: Path) -> None:
    run = T.train(_quality_cfg(tmp_path / "r", quality_from=0.95), progress=False)
    scores = {int(r["step"]): float(r["quality"]) for r in _rows(run) if r["quality"]}
    assert len(scores) == 6  # every 2nd of 12 joint iterations, global steps 26..36
    assert min(scores.values()) < scores[36]  # an earlier score was better: only the rule keeps it out
    # 11 of 12 joint iterations is under 95 %: only the last score counts
    summary = json.loads((run / "summary.json").read_text())
    assert (summary["best_step"], summary["best_score"]) == (36, pytest.approx(scores[36]))


def test_snapshots_copy_the_best_so_far(tmp_path: Path) -> None:
    run = T.train(_quality_cfg(tmp_path / "s", snapshot_minutes=[100.0]), progress=False)  # never reached: at the end
    snap = checkpoint.load(run / "checkpoints" / "best_at_100min.pt")
    assert snap["step"] == json.loads((run / "summary.json").read_text())["best_step"]
    assert np.isfinite(snap["train_state"]["best_score"])


def test_a_holdout_that_leaves_nothing_to_train_on_is_refused() -> None:
    data = load_windows("sines", 8)
    data.windows = data.windows[:3]
    with pytest.raises(ValueError, match="too few"):
        T.Trainer(T.make_config("timegan", "tiny", data="memory", out="", holdout=0.9), data)


def test_the_joint_lr_falls_linearly_over_the_last_share_of_its_iterations() -> None:
    cfg = T.make_config("timegan", "tiny", data="sines", iterations=10, lr=1e-3, joint_lr_decay=0.5)
    tr = T.Trainer(cfg, load_windows("sines", 8))
    seen: dict[str, list[float]] = {"embedding": [], "supervised": [], "joint": []}
    while not tr.finished:
        phase, _, _ = tr.step()
        seen[phase].append(tr.opts["generator"].param_groups[0]["lr"])
    assert seen["embedding"] == seen["supervised"] == [1e-3] * 10, "only the joint phase decays"
    # Iteration i has done i/10 of the phase; the last half falls from 1 to 0.2 of the rate.
    np.testing.assert_allclose(seen["joint"], 1e-3 * np.array([1, 1, 1, 1, 1, 1, 0.8, 0.6, 0.4, 0.2]), rtol=1e-12)


def test_with_a_budget_the_joint_lr_follows_the_clock(tmp_path: Path) -> None:
    cfg = T.make_config(
        "timegan", "tiny", data="sines", out=str(tmp_path / "c"), iterations=10**7, budget_minutes=0.05,
        joint_lr_decay=1.0, quality_every=20, checkpoint_every=0, log_every=50,
    )  # fmt: skip
    tr = T.Trainer(cfg, load_windows("sines", 8))
    (tmp_path / "c").mkdir()
    T.run(tr, tmp_path / "c", progress=False)
    assert tr.state["stopped"][2] == "budget" and tr.joint_clock > 0
    # 10**7 iterations would leave the rate at 1.0 of itself; the clock took it most of the way to 0.
    assert 0 <= tr.opts["generator"].param_groups[0]["lr"] <= 0.5e-3
