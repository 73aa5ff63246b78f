"""The speed benchmarks (GAN and inference-model training) run and print one JSON object each."""

from __future__ import annotations

import json

import pytest

from psg.bench.gan import main


def test_gan_bench_json_is_keyed_by_model_and_preset(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--models", "timegan", "cttgan", "--presets", "tiny", "--steps", "1", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    for model in ("timegan", "cttgan"):
        r = res[model]["tiny"]
        assert r["seq_len"] == 8 and r["batch_size"] == 16
        assert all(r[f"{p}_steps_per_s"] > 0 for p in ("embedding", "supervised", "joint"))
        for variant in ("reference", "fast"):  # both step variants, side by side
            assert all(r[variant][f"{p}_steps_per_s"] > 0 for p in ("embedding", "supervised", "joint"))
        assert r["speedup"]["joint"] == pytest.approx(
            r["fast"]["joint_steps_per_s"] / r["reference"]["joint_steps_per_s"]
        )


def test_inference_bench_json_times_both_variants_at_the_gripper_sizes(capsys: pytest.CaptureFixture[str]) -> None:
    from psg.bench.inference import main as inference_main
    from psg.dataset.features import FORCE_NAMES, MARKER_NAMES

    assert inference_main(["--presets", "quick", "--steps", "2", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)["quick"]
    assert (r["cell"], r["hidden"], r["batch_size"]) == ("lstm", 32, 32)
    assert r["outputs"] == len(FORCE_NAMES) + len(MARKER_NAMES)  # the layout's targets, not literals
    assert r["reference"]["steps_per_s"] > 0 and r["fast"]["steps_per_s"] > 0
    assert r["speedup"] == pytest.approx(r["fast"]["steps_per_s"] / r["reference"]["steps_per_s"])
    with pytest.raises(SystemExit):
        inference_main(["--steps", "0"])
