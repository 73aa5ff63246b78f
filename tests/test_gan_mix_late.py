"""``mix_late``: a run keeps checkpoints of its joint phase's end and samples them alike with best.pt."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from psg.bench.gan_quality import main as main_quality
from psg.gan import best_of, checkpoint
from psg.gan import train as T
from psg.gan.generate import MixedGenerator, TrainedGenerator, interleaved, load_members, load_run
from psg.gan.generate import main as main_generate

# tiny TTGAN, 40 iterations a phase, no early stop: the joint phase is global steps 80..119
JOINT_START = 80


def _cfg(out: Path, **kw: Any) -> T.TrainConfig:
    values: dict[str, Any] = dict(
        data="sines", out=str(out), iterations=40, holdout=0.1, quality_every=5, checkpoint_every=0, log_every=5
    )
    return T.make_config("ttgan", "tiny", **{**values, **kw})


def _late_steps(run: Path) -> list[int]:
    return [int(f.stem.split("_")[1]) for f in checkpoint.late_files(run)]


def test_the_late_checkpoints_fall_evenly_over_the_last_share_and_the_last_at_the_end() -> None:
    cfg = T.TrainConfig(mix_late=3, late_from=0.4)  # at 0.6, 0.8 and 1.0 of the joint phase
    due = lambda saved, progress, last=False: T.late_due(cfg, saved, progress, last)  # noqa: E731
    assert not due([], 0.59) and due([], 0.6) and due([], 0.95)  # a late first one comes when it can
    assert not due([1], 0.79) and due([1], 0.8)
    assert not due([1, 2], 0.99) and due([1, 2], 0.99, last=True)  # the phase's last step, however far it got
    assert not due([1, 2, 3], 1.0, last=True)  # never more than mix_late
    assert not T.late_due(T.TrainConfig(), [], 1.0, True)  # off by default


def test_a_run_samples_its_best_and_late_checkpoints_alike(tmp_path: Path) -> None:
    run = T.train(_cfg(tmp_path / "r", mix_late=3, late_from=0.5), progress=False)
    # at joint iterations 27 (0.5 + 0.5 / 3 of 40 is 26.7), 34 (33.3) and the last one, 40
    assert _late_steps(run) == [JOINT_START + 27, JOINT_START + 34, JOINT_START + 40]
    lates = checkpoint.late_files(run)
    assert checkpoint.load(lates[-1])["step"] == json.loads((run / "summary.json").read_text())["steps_done"]
    gen = load_run(run)
    assert isinstance(gen, MixedGenerator) and len(gen.members) == 4
    windows = gen.sample_labelled(10, seed=5)[0]
    # Window i comes from member i % 4, in the order best.pt, then the late ones oldest first; member j
    # draws with seed 5 + j as that file alone would.
    best = load_run(run / "checkpoints" / checkpoint.BEST)
    np.testing.assert_array_equal(windows[0::4], best.sample_labelled(3, seed=5)[0])
    np.testing.assert_array_equal(windows[1::4], load_run(lates[0]).sample_labelled(3, seed=6)[0])
    np.testing.assert_array_equal(windows[3::4], load_run(lates[2]).sample_labelled(2, seed=8)[0])
    assert not np.array_equal(windows[0::4][:2], windows[1::4][:2])  # the members are different models
    alone = load_run(run, late=False)  # the best checkpoint alone
    assert isinstance(alone, TrainedGenerator)
    np.testing.assert_array_equal(alone.sample_labelled(4, seed=5)[0], best.sample_labelled(4, seed=5)[0])
    # psg.generate samples as trained, or with --late off the best checkpoint alone
    assert main_generate([str(run), "--n", "10", "--seed", "5", "--out", str(tmp_path / "mixed.npy")]) == 0
    np.testing.assert_array_equal(np.load(tmp_path / "mixed.npy"), windows)
    assert main_generate([str(run), "--n", "4", "--seed", "5", "--late", "off", "--out", str(tmp_path / "b.npy")]) == 0
    np.testing.assert_array_equal(np.load(tmp_path / "b.npy"), best.sample_labelled(4, seed=5)[0])


def test_a_resumed_run_writes_each_late_checkpoint_once(tmp_path: Path) -> None:
    cfg = _cfg(tmp_path / "r", mix_late=3, late_from=0.5)
    run = T.train(cfg, stop_at=JOINT_START + 30, progress=False)  # after the first late checkpoint
    assert _late_steps(run) == [JOINT_START + 27]
    T.resume(run, progress=False)
    assert _late_steps(run) == [JOINT_START + 27, JOINT_START + 34, JOINT_START + 40]
    assert checkpoint.load(run)["train_state"]["late_saved"] == _late_steps(run)


def test_late_checkpoints_are_asked_for_only_where_they_exist_and_bad_settings_are_refused(tmp_path: Path) -> None:
    plain = T.train(_cfg(tmp_path / "p", iterations=10), progress=False)
    assert isinstance(load_run(plain), TrainedGenerator)  # without mix_late: best.pt alone, as before
    with pytest.raises(checkpoint.CheckpointError, match="no late checkpoints"):
        load_run(plain, late=True)
    for bad in (dict(mix_late=-1), dict(mix_late=2, late_from=1.0)):
        with pytest.raises(ValueError, match="mix_late"):
            T.train(_cfg(tmp_path / "bad", iterations=2, **bad), progress=False)


def test_a_mixture_of_runs_interleaves_their_members_run_by_run(tmp_path: Path) -> None:
    assert interleaved([[1, 2], [3, 4, 5], [6]]) == [1, 3, 6, 2, 4, 5]  # type: ignore[list-item]
    a = T.train(_cfg(tmp_path / "a", mix_late=2, late_from=0.5, seed=1), progress=False)
    b = T.train(_cfg(tmp_path / "b", mix_late=2, late_from=0.5, seed=2), progress=False)
    gen = load_members([a, b])  # as a best-of --mix run of these two candidates samples
    assert isinstance(gen, MixedGenerator) and len(gen.members) == 6
    order = [a / "checkpoints" / checkpoint.BEST, b / "checkpoints" / checkpoint.BEST]
    order += [f for pair in zip(checkpoint.late_files(a), checkpoint.late_files(b)) for f in pair]
    for member, path in zip(gen.members, order):
        for x, y in zip(member.model.state_dict().values(), load_run(path).model.state_dict().values()):
            assert torch.equal(x, y)


def test_gan_quality_scores_a_late_mixture_as_it_samples_or_the_best_alone(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # a budget the 40 iterations a phase end long before: the late checkpoints fall at joint iterations 34 (0.85 of 40) and 40
    args = ["--data", "sines", "--model", "ttgan", "--preset", "tiny", "--budget-minutes", "10", "--snapshots"]
    args += ["--runs", "1", "--disc-iterations", "1", "--pred-iterations", "1", "--out", str(tmp_path / "gq")]
    assert main_quality([*args, "--set", "iterations=40", "--set", "mix_late=2", "--json"]) == 0
    mixed = json.loads(capsys.readouterr().out)
    assert mixed["late_members"] == 2 and _late_steps(tmp_path / "gq" / "run") == [JOINT_START + 34, JOINT_START + 40]
    assert main_quality([*args, "--score-only", "--late", "off", "--json"]) == 0
    alone = json.loads(capsys.readouterr().out)
    assert alone["late_members"] == 0 and alone["marginal"] != mixed["marginal"]
    assert best_of.read_record(tmp_path / "gq" / "run") is None  # one run, not a best-of run
