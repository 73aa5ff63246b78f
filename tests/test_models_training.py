"""Training loop: tiny runs of every model, exact resume, D gating, the CLI, conditional sampling."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from _models_util import labelled_levels
from psg.gan import cli
from psg.gan import train as T
from psg.gan.generate import load_run


def _cfg(model: str, out: Path, **kw) -> T.TrainConfig:
    return T.make_config(model, "tiny", data="sines", out=str(out), **kw)


def _rows(run_dir: Path) -> list[dict[str, str]]:
    with (run_dir / "losses.csv").open(newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("model", ["timegan", "ttgan"])
def test_tiny_run_logs_three_phases_and_checkpoints(tmp_path: Path, model: str) -> None:
    run = T.train(_cfg(model, tmp_path / "run", iterations=3), progress=False)
    rows = _rows(run)
    assert [r["phase"] for r in rows] == ["embedding"] * 3 + ["supervised"] * 3 + ["joint"] * 3
    for r in rows:
        assert all(np.isfinite(float(v)) for k, v in r.items() if v and k not in ("phase",))
    assert rows[-1]["g"] and rows[-1]["d"] and rows[0]["e0"]
    assert (run / "checkpoints" / "last.pt").resolve().name == "step_00000009.pt"
    assert (run / "config.json").exists() and '"model_config"' in (run / "config.json").read_text()


@pytest.mark.parametrize("stop_at", [5, 14])  # inside the supervised phase, and inside the joint phase
def test_resumed_run_reproduces_the_uninterrupted_run(tmp_path: Path, stop_at: int) -> None:
    kw = dict(iterations=6, checkpoint_every=4)
    full = T.train(_cfg("ttgan", tmp_path / "full", **kw), progress=False)
    part = T.train(_cfg("ttgan", tmp_path / "part", **kw), stop_at=stop_at, progress=False)
    with (part / "losses.csv").open("a") as f:  # a row logged after the checkpoint, then a "crash"
        f.write(f"{stop_at + 1},joint,0,9.9,,,,,,,,\n")
    T.resume(part, progress=False)
    assert _rows(part) == _rows(full)
    a, b = load_run(full).model.state_dict(), load_run(part).model.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_a_finished_run_is_not_overwritten(tmp_path: Path) -> None:
    cfg = _cfg("timegan", tmp_path / "run", iterations=1)
    T.train(cfg, progress=False)
    with pytest.raises(FileExistsError, match="--resume"):
        T.train(cfg, progress=False)


def test_discriminator_is_stepped_only_above_the_threshold(tmp_path: Path) -> None:
    for threshold, should_move in [(1e9, False), (-1.0, True)]:
        cfg = _cfg("timegan", tmp_path / f"t{threshold}", iterations=2, d_threshold=threshold)
        from psg.gan.data import load_windows

        tr = T.Trainer(cfg, load_windows("sines", cfg.seq_len))
        before = [p.clone() for p in tr.model.discriminator.parameters()]
        tr.steps_done = 4  # straight into the joint phase
        _, _, parts = tr.step()
        moved = any(not torch.equal(a, b) for a, b in zip(before, tr.model.discriminator.parameters()))
        assert moved == should_move and parts["d_stepped"] == float(should_move)


def test_cli_trains_and_reports_bad_input_clearly(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cli"
    assert (
        cli.main(
            [
                "timegan",
                "--data",
                "sines",
                "--preset",
                "tiny",
                "--iterations",
                "1",
                "--out",
                str(out),
                "--no-progress",
                "--cell",
                "lstm",
                "--joint-lr",
                "5e-4",
            ]
        )
        == 0
    )
    assert load_run(out).model.cfg.cell == "lstm"
    assert json.loads((out / "config.json").read_text())["joint_lr"] == 5e-4
    assert cli.main(["--resume", str(out), "--no-progress"]) == 0  # already finished: a no-op, still fine
    assert (
        cli.main(["ttgan", "--data", str(tmp_path / "missing.csv"), "--preset", "tiny", "--out", str(tmp_path / "x")])
        == 2
    )
    assert "CSV file not found" in capsys.readouterr().err
    assert cli.main(["cttgan", "--data", "sines", "--preset", "tiny", "--out", str(tmp_path / "y")]) == 2
    assert "needs labelled windows" in capsys.readouterr().err


def test_conditional_sampling_honours_the_label(tmp_path: Path) -> None:
    data = labelled_levels()
    cfg = T.make_config(
        "cttgan",
        "tiny",
        data="memory",
        out=str(tmp_path / "c"),
        iterations=60,
        seq_len=6,
        checkpoint_every=0,
        log_every=20,
    )
    gen = load_run(T.train(cfg, data=data, progress=False))
    low = gen.sample_labelled(200, "low", seed=1)[0][..., 0]
    high = gen.sample_labelled(200, "high", seed=1)[0][..., 0]
    # Real levels are 1.0 and 3.0; the label must pick the class, not just split the samples in two.
    assert low.mean() < 1.6 and high.mean() > 2.4, (low.mean(), high.mean())
    mixed, ids = gen.sample_labelled(400, None, seed=2)  # no label: the training mix of classes
    assert set(np.unique(ids)) == {0, 1}
    assert mixed[ids == 1, :, 0].mean() > mixed[ids == 0, :, 0].mean() + 1.0


def test_joint_lr_applies_to_the_joint_phase_only_and_survives_a_restore() -> None:
    from psg.gan import checkpoint
    from psg.gan import train as T
    from psg.gan.data import load_windows

    cfg = T.make_config("timegan", "tiny", data="memory", out="", seq_len=8, iterations=2, lr=2e-3, joint_lr=5e-4)
    tr = T.Trainer(cfg, load_windows("sines", 8))
    rates = [(tr.step()[0], {g["lr"] for o in tr.opts.values() for g in o.param_groups}) for _ in range(6)]
    assert [p for p, _ in rates] == ["embedding"] * 2 + ["supervised"] * 2 + ["joint"] * 2
    assert [r for _, r in rates] == [{2e-3}] * 4 + [{5e-4}] * 2
    # Optimiser states saved in the joint phase (they carry 5e-4) restored at a supervised step: the
    # next step must go back to lr, even in a trainer that had set lr before the restore.
    again = T.Trainer(cfg, load_windows("sines", 8))
    again.step()
    payload = {
        "model": tr.model.state_dict(),
        "optimizers": {n: o.state_dict() for n, o in tr.opts.items()},
        "rng": checkpoint.rng_state(tr.batches),
        "step": 2,
        "train_state": tr.state,
    }
    again.restore(payload)
    assert again.step()[0] == "supervised"
    assert {g["lr"] for o in again.opts.values() for g in o.param_groups} == {2e-3}
