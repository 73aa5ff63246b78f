"""The metric implementations on cases whose answer is known."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from psg import metrics
from psg.gan.data import sine_windows
from psg.gan.evaluate import main as evaluate_main


@pytest.fixture(scope="module")
def sines() -> np.ndarray:
    return sine_windows(600, seq_len=12, seed=0)


@pytest.fixture(scope="module")
def noise(sines: np.ndarray) -> np.ndarray:
    return np.random.default_rng(1).random(sines.shape).astype(np.float32)


def test_discriminative_score_is_near_0_for_identical_data_and_near_half_for_noise(sines, noise) -> None:
    assert metrics.discriminative_score(sines, sines, iterations=200, seed=0) < 0.1
    assert metrics.discriminative_score(sines, noise, iterations=600, seed=0) > 0.4


def test_predictive_scores_prefer_the_real_distribution(sines, noise) -> None:
    same = metrics.predictive_score_timegan(sines, sines, iterations=300, seed=0)
    wrong = metrics.predictive_score_timegan(sines, noise, iterations=300, seed=0)
    assert same < wrong
    assert metrics.predictive_score_ttgan(sines, sines, epochs=8, seed=0) < metrics.predictive_score_ttgan(
        sines, noise, epochs=8, seed=0
    )
    with pytest.raises(ValueError, match="F >= 2"):
        metrics.predictive_score_timegan(sines[..., :1], sines[..., :1], iterations=1)


def test_cheap_scores_are_zero_for_identical_data_and_grow_with_difference(sines, noise) -> None:
    for score in (metrics.marginal_score, metrics.autocorrelation_score, metrics.correlation_score):
        assert score(sines, sines) == pytest.approx(0.0, abs=1e-12)
        assert score(sines, noise) > 0.1
        assert score(sines, noise) == score(sines, noise)  # deterministic
    assert metrics.marginal_score(sines, sines + 10.0) > 0.95  # all synthetic mass lands in the top bin


def test_repeat_reports_mean_and_std_over_seeds() -> None:
    res = metrics.repeat(lambda seed, offset: float(seed) + offset, runs=3, seed=1, offset=0.5)
    assert res["values"] == [1.5, 2.5, 3.5] and res["mean"] == 2.5 and res["std"] == pytest.approx(1.0)
    assert res["ci95"] == pytest.approx(4.302653 / np.sqrt(3), rel=1e-5)


def test_plots_are_written(sines, noise, tmp_path: Path) -> None:
    paths = metrics.pca_tsne_plots(sines, noise, tmp_path, n=60)
    assert {p.name for p in paths.values()} == {"pca.png", "tsne.png"}
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in paths.values())


def test_evaluate_cli_prints_one_json_object(sines, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    np.save(tmp_path / "syn.npy", sines[:200])
    np.save(tmp_path / "real.npy", sines[200:])
    assert (
        evaluate_main(
            [
                "--real",
                str(tmp_path / "real.npy"),
                "--synthetic",
                str(tmp_path / "syn.npy"),
                "--runs",
                "2",
                "--disc-iterations",
                "5",
                "--pred-iterations",
                "5",
                "--json",
            ]
        )
        == 0
    )
    res = json.loads(capsys.readouterr().out)
    for key in ("discriminative", "predictive"):
        assert set(res[key]) >= {"mean", "std"} and len(res[key]["values"]) == 2
    assert res["n_windows"] == 200 and res["window"] == [12, 5]
    np.save(tmp_path / "short.npy", sines[:10, :6])
    assert evaluate_main(["--real", str(tmp_path / "real.npy"), "--synthetic", str(tmp_path / "short.npy")]) == 2
    assert "steps long" in capsys.readouterr().err


@pytest.mark.parametrize(
    "args, words",
    [
        (["--runs", "0"], "--runs: must be at least 1"),
        (["--runs", "-2"], "--runs: must be at least 1"),
        (["--seq-len", "0"], "--seq-len: must be at least 1"),
    ],
)
def test_evaluate_counts_below_one_are_usage_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args, words
) -> None:
    with pytest.raises(SystemExit) as exc:
        evaluate_main(["--real", "sines", "--synthetic", "sines", *args])
    assert exc.value.code == 2 and words in capsys.readouterr().err


def test_evaluate_names_its_own_flags_for_a_bad_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    passwd = tmp_path / "passwd"
    passwd.write_text("root:x:0:0:root:/root:/bin/bash\n")
    assert evaluate_main(["--real", "sines", "--synthetic", str(passwd), "--seq-len", "8"]) == 2
    err = capsys.readouterr().err
    assert f"--synthetic '{passwd}'" in err and "--data" not in err
    assert evaluate_main(["--real", str(passwd), "--synthetic", "sines", "--seq-len", "8"]) == 2
    assert f"--real '{passwd}'" in capsys.readouterr().err
    assert evaluate_main(["--real", "sines", "--synthetic", str(passwd)]) == 2  # no --seq-len: still not a traceback
    assert "--synthetic" in capsys.readouterr().err
