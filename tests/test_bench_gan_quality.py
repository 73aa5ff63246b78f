"""``psg.bench gan_quality``: ``--set`` preset overrides for quality sweeps, checked before any training, and
``--score-only``, which scores a trained run again without training it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from psg.bench.gan_quality import main, parse_overrides


def test_overrides_are_typed_and_model_fields_go_to_model_args() -> None:
    got = parse_overrides(["batch_size=128", "lr=2e-3", "early_stop=false", "model.num_layers=2", "model.cell=lstm"])
    assert got == {"batch_size": 128, "lr": 0.002, "early_stop": False, "model_args": {"num_layers": 2, "cell": "lstm"}}
    assert parse_overrides(["betas=[0.5, 0.9]"]) == {"betas": (0.5, 0.9)}


@pytest.mark.parametrize(
    "item,message",
    [("batch_size", "KEY=VALUE"), ("batch=3", "not a training field"), ("model.width=3", "no model field")],
)
def test_bad_overrides_are_refused_by_name(item: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        parse_overrides([item])


def test_a_run_with_overrides_records_them(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["--data", "sines", "--model", "timegan", "--preset", "tiny", "--budget-minutes", "0.01"]
    args += ["--snapshots", "--runs", "1", "--disc-iterations", "1", "--pred-iterations", "1"]
    args += ["--set", "batch_size=8", "--set", "model.hidden=4", "--out", str(tmp_path / "gq"), "--json"]
    assert main(args) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["overrides"] == {"batch_size": 8, "model_args": {"hidden": 4}}
    config = json.loads((tmp_path / "gq" / "run" / "config.json").read_text())
    assert config["batch_size"] == 8 and config["model_args"]["hidden"] == 4
    with pytest.raises(SystemExit):
        main([*args[:-3], "--set", "nope=1"])


def test_score_only_scores_the_run_again_without_training(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["--data", "sines", "--model", "timegan", "--preset", "tiny", "--budget-minutes", "0.01", "--snapshots"]
    args += ["--runs", "1", "--disc-iterations", "1", "--pred-iterations", "1", "--out", str(tmp_path / "gq")]
    with pytest.raises(SystemExit):  # nothing trained there yet: refused before any work
        main([*args, "--score-only"])
    assert "no finished training" in capsys.readouterr().err
    assert main([*args, "--json"]) == 0
    first = json.loads(capsys.readouterr().out)
    best = tmp_path / "gq" / "run" / "checkpoints" / "best.pt"
    written = best.stat().st_mtime_ns
    assert main([*args, "--score-only", "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert best.stat().st_mtime_ns == written  # the checkpoint was not trained or written again
    assert again["steps"] == first["steps"] and again["best_step"] == first["best_step"]
    assert again["discriminative"]["mean"] == first["discriminative"]["mean"]  # same checkpoint, same seed


def test_quality_plot_draws_the_runs_and_prints_their_means(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from psg.bench import quality_plot

    args = ["--data", "sines", "--preset", "tiny", "--budget-minutes", "0.01", "--snapshots"]
    args += ["--runs", "1", "--disc-iterations", "1", "--pred-iterations", "1", "--json"]
    for model, seed in (("timegan", 0), ("timegan", 1), ("ttgan", 0)):
        assert main([*args, "--model", model, "--seed", str(seed), "--out", str(tmp_path / f"{model}{seed}")]) == 0
    results = [json.loads((tmp_path / d / "results.json").read_text()) for d in ("timegan0", "timegan1")]
    capsys.readouterr()
    out = tmp_path / "fig" / "quality.png"
    dirs = [str(tmp_path / d) for d in ("timegan0", "timegan1", "ttgan0")]
    assert quality_plot.main([*dirs, "--out", str(out), "--json"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = json.loads(capsys.readouterr().out)["means"]
    assert [(r["series"], r["minutes"], r["runs"]) for r in rows] == [("timegan", 0.01, 2), ("ttgan", 0.01, 1)]
    disc = sum(r["snapshots"][-1]["discriminative"]["mean"] for r in results) / 2
    assert rows[0]["discriminative"] == pytest.approx(disc)


@pytest.mark.parametrize(
    "content,message",
    [
        (None, "no such file"),
        ("not json {", "not JSON"),
        ('{"data": "sines"}', "not a gan_quality result"),
        ('{"data": "sines", "model": "ttgan", "snapshots": []}', "without snapshots"),
        ('{"data": "sines", "model": "ttgan", "snapshots": [{"minutes": 2}]}', "both scores"),
    ],
)
def test_quality_plot_refuses_what_is_not_a_result(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str | None, message: str
) -> None:
    from psg.bench import quality_plot

    bad = tmp_path / "results.json"
    if content is not None:
        bad.write_text(content)
    out = tmp_path / "quality.png"
    assert quality_plot.main([str(bad), "--out", str(out)]) == 2
    assert message in capsys.readouterr().err and not out.exists()


def test_mix_scores_the_candidates_of_a_best_of_run_together(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["--data", "sines", "--model", "ttgan", "--preset", "tiny", "--budget-minutes", "0.02", "--snapshots"]
    args += ["--runs", "1", "--disc-iterations", "1", "--pred-iterations", "1", "--best-of", "2", "--threads", "2"]
    args += ["--out", str(tmp_path / "gq"), "--json"]
    assert main(args) == 0
    picked = json.loads(capsys.readouterr().out)
    assert main([*args, "--score-only", "--mix"]) == 0
    mixed = json.loads(capsys.readouterr().out)
    assert picked["best_of"]["mix"] is False and mixed["best_of"]["mix"] is True
    assert mixed["steps"] == picked["steps"]  # the same training, scored again
    assert mixed["marginal"] != picked["marginal"]  # on other windows: half of them from the other candidate
    one = ["--data", "sines", "--model", "timegan", "--preset", "tiny", "--out", str(tmp_path / "one")]
    one += ["--pred-iterations", "1"]
    assert main([*one, "--budget-minutes", "0.01", "--snapshots", "--runs", "1", *("--disc-iterations", "1")]) == 0
    with pytest.raises(SystemExit):
        main([*one, "--score-only", "--mix"])
    assert "not a best-of run" in capsys.readouterr().err
