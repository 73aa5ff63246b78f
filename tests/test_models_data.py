"""Benchmark and file data for the generative models, TimeGAN's preprocessing, and psg data sets."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from _dataset_util import synthetic
from psg.gan import cli
from psg.gan import train as T
from psg.gan.data import DataError, load_windows, stocks_csv
from psg.gan.generate import load_run


def test_sines_follow_timegan() -> None:
    ws = load_windows("sines", 24)
    assert ws.windows.shape == (10_000, 24, 5)
    assert ws.windows.min() >= 0.45 and ws.windows.max() <= 1.0  # (sin + 1) / 2 with arguments in [0, 2.4]


@pytest.mark.skipif(
    not stocks_csv().is_file(),
    reason=f"the Stocks CSV is not shipped and not at {stocks_csv()}: "
    "set PSG_STOCKS_CSV to run this test (README, 'Synthetic data')",
)
def test_stocks_windows_are_timegans() -> None:
    ws = load_windows("stocks", 24)
    assert ws.windows.shape == (3685 - 24, 24, 6)  # starts 0 .. N - T - 1
    assert ws.feature_names == ["Open", "High", "Low", "Close", "Adj_Close", "Volume"]
    # Rows are reversed as TimeGAN does, so some window starts with the file's last row.
    last_row = np.loadtxt(stocks_csv(), delimiter=",", skiprows=1)[-1]
    assert any(np.allclose(w[0], last_row, rtol=1e-6) for w in ws.windows)


def test_missing_stocks_csv_says_how_to_get_it(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PSG_STOCKS_CSV", str(tmp_path / "nowhere.csv"))
    with pytest.raises(DataError) as exc:
        load_windows("stocks", 24)
    msg = str(exc.value)
    assert str(tmp_path / "nowhere.csv") in msg and "jsyoon0823/TimeGAN" in msg and "PSG_STOCKS_CSV" in msg


def test_bad_files_get_clear_errors(tmp_path: Path) -> None:
    (tmp_path / "bad.csv").write_text("a,b\n1,2\n3,x\n")
    with pytest.raises(DataError, match="bad.csv:3: non-numeric"):
        load_windows(str(tmp_path / "bad.csv"), 1)
    (tmp_path / "short.csv").write_text("a,b\n1,2\n3,4\n")
    with pytest.raises(DataError, match="too short"):
        load_windows(str(tmp_path / "short.csv"), 24)
    with pytest.raises(DataError, match="not 'sines'"):
        load_windows(str(tmp_path / "data.parquet"), 24)


def test_csv_label_column_cuts_windows_inside_one_label(tmp_path: Path) -> None:
    rows = [f"{i},{'free' if i < 30 else 'tip'}" for i in range(60)]
    (tmp_path / "l.csv").write_text("x,behaviour\n" + "\n".join(rows) + "\n")
    ws = load_windows(str(tmp_path / "l.csv"), 5, label_key="behaviour")
    assert ws.label_names == ["free", "tip"] and len(ws.windows) == 2 * (30 - 5)
    for w, k in zip(ws.windows, ws.labels):
        assert (w[:, 0] < 30).all() if k == 0 else (w[:, 0] >= 30).all()


def test_cttgan_trains_on_a_psg_data_set_with_behaviour_labels(tmp_path: Path) -> None:
    root, _ = synthetic(tmp_path / "ds", lengths=(20, 20, 20, 20))
    ws = load_windows(str(root), 8, label_key="behaviour")
    assert ws.label_names == ["free", "tip"] and ws.windows.shape[1] == 8 and ws.fps == 10.0
    cfg = T.make_config(
        "cttgan", "tiny", data=str(root), out=str(tmp_path / "run"), iterations=1, label_key="behaviour"
    )
    gen = load_run(T.train(cfg, progress=False))
    assert gen.data["label_names"] == ["free", "tip"] and gen.data["groups"]["inputs"]
    with pytest.raises(DataError, match="no 'colour'"):
        load_windows(str(root), 8, label_key="colour")


@pytest.mark.parametrize("suffix, words", [(".csv", "not a text CSV file"), (".npy", "not a NumPy .npy file")])
def test_random_bytes_name_the_file_and_never_suggest_unpickling(tmp_path: Path, suffix: str, words: str) -> None:
    bad = tmp_path / f"noise{suffix}"
    bad.write_bytes(b"\xde\xad\xbe\xef" + bytes(range(256)) * 8)
    with pytest.raises(DataError) as exc:
        load_windows(str(bad), 8)
    assert str(bad) in str(exc.value) and words in str(exc.value) and "allow_pickle" not in str(exc.value)
    assert cli.main(["timegan", "--data", str(bad), "--preset", "tiny", "--out", str(tmp_path / "run")]) == 2
    assert not (tmp_path / "run").exists()


def test_an_object_npy_is_refused_without_allow_pickle_advice(tmp_path: Path) -> None:
    bad = tmp_path / "objects.npy"
    np.save(bad, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(DataError, match="never loads pickles") as exc:
        load_windows(str(bad), 8)
    assert "allow_pickle" not in str(exc.value)
