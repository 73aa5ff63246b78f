"""``python -m psg.experiment`` end to end on a tiny single-finger-shaped data set (issue 6 and 7)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from _experiment_util import write_finger_dataset
from psg.experiment import make_config, run_experiment
from psg.experiment.__main__ import main


@pytest.fixture(scope="module")
def finger(tmp_path_factory) -> Path:
    """With an occluded marker, a stale load cell and a missing flex sample (see _experiment_util)."""
    return write_finger_dataset(tmp_path_factory.mktemp("psf") / "ds", gaps=True)


def _quiet(_: str) -> None:
    pass


@pytest.fixture(scope="module")
def tiny_a(finger, tmp_path_factory) -> Path:
    """REPORT_DIR of experiment A, preset tiny (2 seeds), run once for the tests below."""
    out = tmp_path_factory.mktemp("a")
    run_experiment("a", finger, make_config("tiny"), out, log=_quiet)
    return out


def test_experiment_a_writes_tables_figures_and_every_number(tiny_a):
    tmp_path = tiny_a
    text = (tmp_path / "report.md").read_text()
    # The report names the groups it evaluated (nothing about a gripper's 6 / 93 columns).
    assert "targets = `force` (2), `markers` (4)" in text and "inputs = 2 features" in text
    for cond in ("Complete", "Half", "Synthetic", "Mixed", "Half + rgw", "Half + spawner"):
        assert f"| {cond} |" in text
    assert "Mixed vs Half on markers: " in text and "95 % CI [" in text and "over 2 seeds" in text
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
    overall = res["result"]["groups"]["Overall"]
    # Paired comparisons per target group, each with its interval and the verdict read from it.
    comps = overall["comparisons"]
    assert {(c["a"], c["b"]) for c in comps if c["group"] == "force"} >= {("Mixed", "Half"), ("Mixed", "Complete")}
    assert any(c.get("best_augmentation") and c["b"].startswith("Half + ") for c in comps)
    for c in comps:
        lo, hi = c["ci95"]
        assert lo <= c["diff_mean"] <= hi and c["n"] == 2
        assert c["verdict"] == ("better" if hi < 0 else "worse" if lo > 0 else "no difference shown")
    # Every window used except those missing an input: the flex gap drops the test windows holding it, the
    # marker and load-cell gaps are masked, not dropped.
    win = overall["windows"]
    T, stride = 12, 3
    per_episode = -(-T // stride)  # test windows (stride 3) holding one given step: ceil(12 / 3) = 4
    assert win["dropped_missing_input"] == 4 * per_episode and win["dropped_by_input"] == {"flex": 4 * per_episode}
    assert win["used"] == sum(win["used_by_split"].values())
    assert win["used_fraction"] == pytest.approx(win["used"] / (win["used"] + win["dropped_missing_input"]))
    assert 0 < win["targets_masked_fraction"]["markers"] < 0.05 and 0 < win["targets_masked_fraction"]["force"] < 0.05
    observed = {r["observed"]["force"] for r in runs}
    assert len(observed) == 1 and observed.pop() < overall["test_windows"] * T * 2  # masked values left out
    assert all(len(r["val_loss"]) == r["epochs"] and r["val_windows"] == overall["val_windows"] for r in runs)
    assert "by_scenario" in overall and "comparisons" in overall["by_scenario"]["osc_tip"]
    # tiny trains on Overall only; each scenario gets the Overall models' scores on its own test windows, and a
    # force that is only sensor noise (free bending) is flagged next to its number instead of given a verdict.
    free = text[text.index("## osc_free: the Overall models") : text.index("## rand_tip")]
    assert "| Complete |" in free and " ⚠ |" in free and "no verdict Mixed vs Half on force" in free
    assert "ground truth of `force`" in free and "essentially noise" in free
    tip = text[text.index("## osc_tip: the Overall models") : text.index("## osc_free")]
    assert "essentially noise" not in tip.split("ground truth of `markers`")[0]
    by_scenario = res["result"]["groups"]["Overall"]["by_scenario"]
    assert (
        not by_scenario["osc_free"]["truth"]["force"]["meaningful"]
        and by_scenario["osc_tip"]["truth"]["force"]["meaningful"]
    )
    assert by_scenario["osc_free"]["table"]["Half"]["force"]["values"] == [
        r["nrmse_by_scenario"]["osc_free"]["force"] for r in runs if r["condition"] == "Half"
    ]


def test_compensation_and_b_run_and_report(finger, tmp_path):
    cfg = make_config("tiny", runs=1)
    comp = run_experiment("compensation", finger, cfg, tmp_path / "c", log=_quiet).read_text()
    assert "Compensated" in comp and (tmp_path / "c" / "figures" / "nrmse_vs_amount.png").exists()
    b = run_experiment("b", finger, cfg, tmp_path / "b", log=_quiet).read_text()
    assert "## Skew: 50 % of `free` removed" in b and "## Skew: 50 % of `tip` removed" in b
    assert "| Mixed-CTTGAN |" in b and "| Mixed-TTGAN |" in b and "| Skewed |" in b
    free_only = b[b.index("Test windows of `free` only") : b.index("## Skew: 50 % of `tip`")]
    assert "no verdict Mixed-CTTGAN vs Skewed on force" in free_only
    res = json.loads((tmp_path / "b" / "results.json").read_text())["result"]
    assert {c["b"] for c in res["skews"]["tip"]["comparisons"]} == {"Skewed", "Mixed-TTGAN"}
    assert res["windows"]["dropped_missing_input"] > 0
    comp_res = json.loads((tmp_path / "c" / "results.json").read_text())["result"]
    assert {(c["a"], c["b"], c["fraction"]) for c in comp_res["comparisons"]} == {
        ("Compensated", "Original-only", 0.5),
        ("Compensated", "Complete", 0.5),
    }


def test_b_without_behaviour_labels_says_so(tmp_path, capsys):
    plain = write_finger_dataset(tmp_path / "plain", labelled=False)
    code = main(["b", "--data", str(plain), "--preset", "tiny", "--out", str(tmp_path / "out")])
    assert code == 2
    assert "needs a 'behaviour' label" in capsys.readouterr().err


def test_too_small_a_data_set_is_a_clear_error(finger, tmp_path, capsys):
    code = main(["a", "--data", str(finger), "--preset", "tiny", "--train-samples", "5000", "--out", str(tmp_path)])
    assert code == 2
    assert "fewer than train 5000" in capsys.readouterr().err


def test_merging_single_seed_results_gives_the_same_tables_and_comparisons(tiny_a, tmp_path):
    from psg.experiment.merge import main as merge_main

    res = json.loads((tiny_a / "results.json").read_text())
    for seed in (0, 1):  # what `--runs 1 --seed S` writes: the same runs, one seed each
        part = json.loads(json.dumps(res))
        part["config"].update(seed=seed, runs=1)
        for g in part["result"]["groups"].values():
            g["runs"] = [r for r in g["runs"] if r["seed"] == seed]
        part["result"]["predictive"] = [p for p in part["result"]["predictive"] if p["seed"] == seed]
        (tmp_path / f"s{seed}").mkdir()
        (tmp_path / f"s{seed}" / "results.json").write_text(json.dumps(part))
    assert merge_main([str(tmp_path / "m"), str(tmp_path / "s1"), str(tmp_path / "s0")]) == 0
    merged = json.loads((tmp_path / "m" / "results.json").read_text())
    want, got = res["result"]["groups"]["Overall"], merged["result"]["groups"]["Overall"]
    assert got["table"] == want["table"] and got["comparisons"] == want["comparisons"]
    assert got["by_scenario"]["osc_tip"]["comparisons"] == want["by_scenario"]["osc_tip"]["comparisons"]
    assert merged["config"]["runs"] == 2 and "Mixed vs Half" in (tmp_path / "m" / "summary.md").read_text()
    # The same seed twice, or different configs, cannot be merged.
    assert merge_main([str(tmp_path / "x"), str(tmp_path / "s0"), str(tmp_path / "s0")]) == 2


def test_unknown_augmentation_is_refused_before_any_work(finger, tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(
            ["a", "--data", str(finger), "--preset", "tiny", "--augmentations", "jitter,warp9", "--out", str(tmp_path)]
        )
    assert e.value.code == 2 and "unknown augmentation(s) ['warp9']" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())
