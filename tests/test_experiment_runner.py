"""``python -m psg.experiment`` end to end on a tiny single-finger-shaped data set (issue 6 and 7)."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from psg.experiment import make_config, run_experiment
from psg.experiment.__main__ import main

from _experiment_util import write_finger_dataset


@pytest.fixture(scope="module")
def finger(tmp_path_factory) -> Path:
    return write_finger_dataset(tmp_path_factory.mktemp("psf") / "ds")


def _quiet(_: str) -> None:
    pass


def test_experiment_a_writes_tables_figures_and_every_number(finger, tmp_path):
    report = run_experiment("a", finger, make_config("tiny"), tmp_path, log=_quiet)
    text = report.read_text()
    # The report names the groups it evaluated (nothing about a gripper's 6 / 93 columns).
    assert "targets = `force` (2), `markers` (4)" in text and "inputs = 2 features" in text
    for cond in ("Complete", "Half", "Synthetic", "Mixed", "Half + rgw", "Half + spawner"):
        assert f"| {cond} |" in text
    assert "Mixed" in text and ("beats Half" in text or "not beat Half" in text or "than Half" in text)
    for fig in ("estimation_over_time.png", "trajectory.png", "error_over_time.png", "tsne_ttgan/tsne.png"):
        assert (tmp_path / "figures" / fig).stat().st_size > 1000
    res = json.loads((tmp_path / "results.json").read_text())
    assert res["config"]["preset"] == "tiny" and res["groups"]["targets"]["force"] == ["force_x", "force_y"]
    runs = res["result"]["groups"]["Overall"]["runs"]
    assert {r["seed"] for r in runs} == {0, 1} and len(runs) == 2 * 10
    table = res["result"]["groups"]["Overall"]["table"]
    half = [r["nrmse"]["force"] for r in runs if r["condition"] == "Half"]
    assert table["Half"]["force"]["values"] == half and all(v > 0 for v in half)
    assert {"TTGAN", "TimeGAN"} <= set(res["result"]["predictive"][0])
    # tiny trains on Overall only; each scenario gets the Overall models' scores on its own test windows, and a
    # force that is only sensor noise (free bending) is flagged next to its number instead of given a verdict.
    free = text[text.index("## osc_free: the Overall models"):text.index("## rand_tip")]
    assert "| Complete |" in free and " ⚠ |" in free and "no verdict Mixed vs Half on force" in free
    assert "ground truth of `force`" in free and "essentially noise" in free
    tip = text[text.index("## osc_tip: the Overall models"):text.index("## osc_free")]
    assert "essentially noise" not in tip.split("ground truth of `markers`")[0]
    by_scenario = res["result"]["groups"]["Overall"]["by_scenario"]
    assert not by_scenario["osc_free"]["truth"]["force"]["meaningful"] and by_scenario["osc_tip"]["truth"]["force"]["meaningful"]
    assert by_scenario["osc_free"]["table"]["Half"]["force"]["values"] == [r["nrmse_by_scenario"]["osc_free"]["force"]
                                                                           for r in runs if r["condition"] == "Half"]


def test_compensation_and_b_run_and_report(finger, tmp_path):
    cfg = make_config("tiny", runs=1)
    comp = run_experiment("compensation", finger, cfg, tmp_path / "c", log=_quiet).read_text()
    assert "Compensated" in comp and (tmp_path / "c" / "figures" / "nrmse_vs_amount.png").exists()
    b = run_experiment("b", finger, cfg, tmp_path / "b", log=_quiet).read_text()
    assert "## Skew: 50 % of `free` removed" in b and "## Skew: 50 % of `tip` removed" in b
    assert "| Mixed-CTTGAN |" in b and "| Mixed-TTGAN |" in b and "| Skewed |" in b
    free_only = b[b.index("Test windows of `free` only"):b.index("## Skew: 50 % of `tip`")]
    assert "no verdict Mixed-CTTGAN vs Skewed on force" in free_only


def test_b_without_behaviour_labels_says_so(tmp_path, capsys):
    plain = write_finger_dataset(tmp_path / "plain", labelled=False)
    code = main(["b", "--data", str(plain), "--preset", "tiny", "--out", str(tmp_path / "out")])
    assert code == 2
    assert "needs a 'behaviour' label" in capsys.readouterr().err


def test_too_small_a_data_set_is_a_clear_error(finger, tmp_path, capsys):
    code = main(["a", "--data", str(finger), "--preset", "tiny", "--train-samples", "5000", "--out", str(tmp_path)])
    assert code == 2
    assert "fewer than train 5000" in capsys.readouterr().err
