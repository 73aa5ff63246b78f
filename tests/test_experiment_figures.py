"""The report says what actually trained, and its figures name what they show (issue 16, items 17-19)."""

from __future__ import annotations

from pathlib import Path

from _experiment_util import write_finger_dataset
from psg.experiment import make_config, run_experiment
from psg.experiment.synth import describe_generator


def test_the_generator_line_gives_the_resolved_settings_not_the_preset_names() -> None:
    line = describe_generator(make_config("quick"), "ttgan")
    assert "preset `cpu`" in line and "within a 1.5-minute budget" in line and "batch 64" in line
    assert "windows of 24" in line and "hidden 24" in line and "d_model 32" in line  # the cpu preset's values
    line = describe_generator(make_config("quick", gan={"batch_size": 32, "model_args": {"d_model": 48}}), "ttgan")
    assert "batch 32" in line and "d_model 48" in line  # an experiment's overrides, not the preset's values
    assert line.endswith("; the sliced distance, weight 1")  # the cpu preset's loss is not the protocol's
    line = describe_generator(make_config("quick", gan={"model_args": {"sliced": 0.0}}), "cttgan")
    assert line.startswith("CTTGAN") and "sliced" not in line


def test_report_names_the_generators_and_embeds_pca_and_tsne(tmp_path: Path) -> None:
    data = write_finger_dataset(tmp_path / "ds")
    report = run_experiment("a", data, make_config("tiny"), tmp_path / "r", log=lambda _: None).read_text()
    assert "generative models (as trained): TTGAN from preset `tiny`: 4 iterations per phase" in report
    assert "; TIMEGAN from preset `tiny`" in report
    for model in ("ttgan", "timegan"):
        for kind in ("tsne", "pca"):
            assert f"figures/tsne_{model}/{kind}.png" in report
            assert (tmp_path / "r" / "figures" / f"tsne_{model}" / f"{kind}.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "r" / "figures" / "error_over_time.png").is_file()
