"""``psg.bench gan_quality --set``: preset overrides for quality sweeps, checked before any training."""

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
