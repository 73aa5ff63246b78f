"""The GAN speed benchmark runs and prints one JSON object keyed by model and preset."""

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
