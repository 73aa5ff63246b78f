"""Sampling: physical units (inverse scaling), labels, and output that psg.dataset reads back."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

import psg.dataset as psgds
from _models_util import labelled_levels
from psg.gan import train as T
from psg.gan.generate import LabelError, load_run, main, sample


@pytest.fixture(scope="module")
def csv_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, np.ndarray]:
    """A tiny TimeGAN trained on a CSV whose columns live on very different physical scales."""
    d = tmp_path_factory.mktemp("csvrun")
    rng = np.random.default_rng(0)
    t = np.arange(300)
    cols = np.stack([150 + 50 * np.sin(t / 9), 1e6 * (2 + rng.random(300)), -5 + 0.01 * t], axis=1)
    (d / "rig.csv").write_text("price,volume,temp\n" + "\n".join(",".join(f"{v:.6f}" for v in r) for r in cols) + "\n")
    cfg = T.make_config("timegan", "tiny", data=str(d / "rig.csv"), out=str(d / "run"), iterations=2)
    return T.train(cfg, progress=False), cols


def test_samples_are_inverse_scaled_into_physical_units(csv_run: tuple[Path, np.ndarray]) -> None:
    run, cols = csv_run
    gen = load_run(run)
    x = sample(gen, 64, seed=5)
    assert x.shape == (64, 8, 3)
    lo, hi = cols.min(axis=0), cols.max(axis=0)
    assert ((x >= lo - 1e-3 * np.abs(lo)) & (x <= hi + 1e-3 * np.abs(hi))).all()  # recovery ends in a sigmoid
    assert x[..., 1].mean() > 1e5  # volume in its own unit, not [0, 1]
    scaled = gen.model.sample(64, generator=torch.Generator().manual_seed(5)).numpy()
    np.testing.assert_allclose(gen.scaler.transform(x), scaled, atol=1e-5)  # the exact inverse of the scaler
    np.testing.assert_array_equal(sample(run, 4, seed=1), sample(run, 4, seed=1))  # seeded


def test_generated_data_set_is_read_by_the_same_loader(csv_run: tuple[Path, np.ndarray], tmp_path: Path) -> None:
    run, _ = csv_run
    assert main([str(run), "--n", "5", "--out", str(tmp_path / "syn")]) == 0
    ds = psgds.load(tmp_path / "syn")
    assert ds.feature_names == ["price", "volume", "temp"] and len(ds.episodes) == 5
    assert ds.episodes[0].data.shape == (8, 3) and ds.episodes[0].meta["source"] == "synthetic"
    assert main([str(run), "--n", "7", "--out", str(tmp_path / "syn.npy")]) == 0
    assert np.load(tmp_path / "syn.npy").shape == (7, 8, 3)


def test_conditional_samples_carry_their_label_and_bad_labels_are_refused(
    tmp_path: Path, csv_run: tuple[Path, np.ndarray]
) -> None:
    cfg = T.make_config("cttgan", "tiny", data="memory", out=str(tmp_path / "c"), iterations=1, seq_len=6)
    run = T.train(cfg, data=labelled_levels(n=40), progress=False)
    assert main([str(run), "--n", "3", "--label", "high", "--out", str(tmp_path / "syn")]) == 0
    ds = psgds.load(tmp_path / "syn")
    assert [e.meta["behaviour"] for e in ds.episodes] == ["high"] * 3 and ds.units == {"level": "V", "ramp": "s"}
    assert ds.fps == 10.0
    gen = load_run(run)
    _, ids = gen.sample_labelled(3, [0, "1", "high"])  # an index, an index as the CLI passes it, a name
    assert ids.tolist() == [0, 1, 1]
    with pytest.raises(LabelError, match="unknown label"):
        gen.sample_labelled(2, "sideways")
    with pytest.raises(LabelError, match="unconditional"):
        load_run(csv_run[0]).sample_labelled(2, "high")
    assert main([str(run), "--n", "2", "--label", "7", "--out", str(tmp_path / "bad.npy")]) == 2


@pytest.mark.parametrize("n", ["0", "-3", "two"])
def test_window_count_below_one_is_a_usage_error_and_writes_nothing(csv_run, tmp_path, capsys, n) -> None:
    with pytest.raises(SystemExit) as exc:
        main([str(csv_run[0]), "--n", n, "--out", str(tmp_path / "syn")])
    assert exc.value.code == 2 and "--n" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("content", [b"root:x:0:0:root:/root:/bin/bash\n", b"PK\x03\x04 not really a zip"])
def test_a_file_that_is_not_a_checkpoint_is_named_without_a_traceback(tmp_path, capsys, content) -> None:
    bogus = tmp_path / "passwd"
    bogus.write_bytes(content)
    assert main([str(bogus), "--n", "3", "--out", str(tmp_path / "syn")]) == 2
    err = capsys.readouterr().err
    assert str(bogus) in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["passwd"]


def test_existing_output_is_refused_before_sampling(csv_run, tmp_path, capsys) -> None:
    (tmp_path / "syn").mkdir()
    (tmp_path / "syn" / "keep.txt").write_text("mine")
    with pytest.raises(SystemExit) as exc:
        main([str(csv_run[0]), "--n", "3", "--out", str(tmp_path / "syn")])
    assert exc.value.code == 2 and "not an empty directory" in capsys.readouterr().err
    assert [p.name for p in (tmp_path / "syn").iterdir()] == ["keep.txt"]


def test_generated_windows_are_one_file_and_their_labels_show_in_info(tmp_path: Path) -> None:
    import json

    from psg.dataset.info import summary

    cfg = T.make_config("cttgan", "tiny", data="memory", out=str(tmp_path / "c"), iterations=1, seq_len=6)
    run = T.train(cfg, data=labelled_levels(n=40), progress=False)
    assert main([str(run), "--n", "50", "--label", "high", "--out", str(tmp_path / "syn")]) == 0
    assert [p.name for p in (tmp_path / "syn" / "data").iterdir()] == ["packed_000000-000049.parquet"]
    assert psgds.check(tmp_path / "syn") == []
    s = summary(tmp_path / "syn")
    assert s["problems"] == [] and list(s["per_scenario"]) == ["synthetic (cttgan, behaviour high)"]
    assert s["per_scenario"]["synthetic (cttgan, behaviour high)"]["episodes"] == 50
    json.dumps(s)  # what `info --json` prints
