"""Training data for the generative models: the TimeGAN benchmarks, any numeric CSV, and psg data sets.

Everything is returned as a :class:`WindowSet`: windows (n, T, F) in physical units plus names, units and
optional per-window class labels (for CTTGAN). Scaling to [0, 1] is the trainer's business
(``psg.dataset.MinMaxScaler``, saved in every checkpoint), so generated data can be un-scaled exactly.

``spec`` (the ``--data`` argument) is one of:

* ``sines``: TimeGAN's sine benchmark, 10 000 x T x 5, seeded;
* ``stocks``: TimeGAN's Google stock CSV (``$PSG_STOCKS_CSV``, else ``../shared/data/timegan/stock_data.csv``
  from the repository root), preprocessed as TimeGAN does;
* ``FILE.csv``: numeric columns with a header row (optionally one text label column);
* ``FILE.npy``: an array of windows (n, T, F);
* ``DIR``: a data set written by :mod:`psg.dataset` (episodes are cut into windows; labels come from
  each episode's meta, key ``label_key``).
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import psg.dataset as psgds
from psg import PsgError
from psg.dataset.import_.errors import SourceFileError
from psg.dataset.import_.readers import check_text, load_npy

REPO_ROOT = Path(__file__).resolve().parents[3]
STOCKS_CSV = Path("..") / "shared" / "data" / "timegan" / "stock_data.csv"  # relative to the repository root


class DataError(PsgError, ValueError):
    """The training or evaluation data cannot be used as asked (missing, non-numeric, too short...)."""


@dataclass
class WindowSet:
    windows: np.ndarray  # (n, T, F) float32 windows in physical units
    feature_names: list[str]  # F column names
    units: list[str] = field(default_factory=list)  # F unit strings ("" when unknown)
    labels: np.ndarray | None = None  # (n,) int64 class index of each window, or None (unlabelled)
    label_names: list[str] = field(default_factory=list)  # class index -> label value
    label_key: str | None = None  # which episode-meta key (or CSV column) the labels came from
    fps: float | None = None  # sampling rate in Hz, when known
    groups: dict | None = None  # psg.dataset feature groups ({"inputs": [...], "targets": {...}}), when known
    source: str = ""  # where the windows came from (for the run's record)
    gaps: bool = False  # NaN marks a missing value (trained with masked losses); inf is never allowed

    def __post_init__(self) -> None:
        if self.windows.ndim != 3:
            raise DataError(f"windows must be (n, T, F), got shape {self.windows.shape}")
        if not self.units:
            self.units = [""] * self.windows.shape[2]
        if len(self.feature_names) != self.windows.shape[2] or len(self.units) != self.windows.shape[2]:
            raise DataError("feature_names and units must name every feature")
        bad = np.isinf(self.windows).any() if self.gaps else not np.isfinite(self.windows).all()
        if bad:
            raise DataError(f"{self.source or 'data'}: windows contain {'inf' if self.gaps else 'NaN or inf'}")


def sine_windows(n: int = 10_000, seq_len: int = 24, dim: int = 5, seed: int = 0) -> np.ndarray:
    """TimeGAN's sines: per window and feature, freq and phase ~ U(0, 0.1), x_t = (sin(freq t + phase) + 1) / 2."""
    rng = np.random.default_rng(seed)
    freq = rng.uniform(0, 0.1, size=(n, 1, dim))
    phase = rng.uniform(0, 0.1, size=(n, 1, dim))
    t = np.arange(seq_len, dtype=np.float64)[None, :, None]  # (1, T, 1)
    return ((np.sin(freq * t + phase) + 1) * 0.5).astype(np.float32)  # (n, T, dim)


def timegan_windows(series: np.ndarray, seq_len: int) -> np.ndarray:
    """TimeGAN's stride-1 windows of a (N, F) series: starts 0 .. N - seq_len - 1, i.e. N - seq_len windows."""
    n = len(series) - seq_len
    if n < 1:
        raise DataError(f"a series of {len(series)} rows is too short for windows of {seq_len} (need {seq_len + 1})")
    return np.stack([series[i : i + seq_len] for i in range(n)]).astype(np.float32)


def read_csv(path: Path, label_column: str | None = None) -> tuple[list[str], np.ndarray, list[str] | None]:
    """A CSV with a header: (numeric column names, values (N, F), text labels per row or None)."""
    if not path.is_file():
        raise DataError(f"CSV file not found: {path}")
    try:
        check_text(path)  # a binary file named .csv: say so, with its name
    except SourceFileError as e:
        raise DataError(str(e)) from None
    with path.open(newline="", errors="strict") as f:
        try:
            rows = list(csv.reader(f))
        except (UnicodeDecodeError, csv.Error) as e:
            raise DataError(f"{path}: not a readable text CSV file ({e})") from None
    if len(rows) < 2:
        raise DataError(f"{path}: needs a header row and at least one data row")
    header, body = [h.strip() for h in rows[0]], rows[1:]
    if label_column is not None and label_column not in header:
        raise DataError(f"{path}: label column {label_column!r} not in header {header}")
    li = header.index(label_column) if label_column is not None else -1
    names = [h for i, h in enumerate(header) if i != li]
    values = np.empty((len(body), len(names)), dtype=np.float64)
    for r, row in enumerate(body):
        if len(row) != len(header):
            raise DataError(f"{path}:{r + 2}: {len(row)} fields, header has {len(header)}")
        try:
            values[r] = [float(v) for i, v in enumerate(row) if i != li]
        except ValueError as exc:
            raise DataError(f"{path}:{r + 2}: non-numeric value ({exc})") from None
    labels = [row[li].strip() for row in body] if li >= 0 else None
    return names, values, labels


def csv_windows(
    path: Path, seq_len: int, *, reverse: bool = False, label_column: str | None = None, seed: int = 0
) -> WindowSet:
    """Windows of a CSV, shuffled. With ``label_column``, windows are cut inside runs of one label."""
    names, values, row_labels = read_csv(path, label_column)
    if reverse:  # TimeGAN flips the stock rows "to make chronological" (the file already is): replicate it
        values = values[::-1]
        row_labels = row_labels[::-1] if row_labels is not None else None
    if row_labels is None:
        windows, labels, label_names = timegan_windows(values, seq_len), None, []
    else:
        label_names = sorted(set(row_labels))
        parts, part_labels = [], []
        start = 0
        for i in range(1, len(values) + 1):  # split into runs of a constant label
            if i == len(values) or row_labels[i] != row_labels[start]:
                if i - start > seq_len:
                    parts.append(timegan_windows(values[start:i], seq_len))
                    part_labels += [label_names.index(row_labels[start])] * len(parts[-1])
                start = i
        if not parts:
            raise DataError(f"{path}: no run of one label is longer than {seq_len} rows")
        windows, labels = np.concatenate(parts), np.asarray(part_labels, dtype=np.int64)
    order = np.random.default_rng(seed).permutation(len(windows))  # TimeGAN shuffles the windows
    return WindowSet(
        windows[order],
        names,
        labels=None if labels is None else labels[order],
        label_names=label_names,
        label_key=label_column,
        source=str(path),
    )


STOCKS_SHA256 = "134b8a00eb4eefa3242dd7ae85144082da80dedf75a1a656d5d08f97cd95277a"  # the file TimeGAN's results used
STOCKS_HOWTO = (  # not shipped: the prices come from Yahoo Finance, whose terms do not allow passing them on
    "TimeGAN's Stocks data (daily GOOG prices from Yahoo Finance, 3685 rows) is not shipped with psg. Download "
    "data/stock_data.csv from the TimeGAN repository (jsyoon0823/TimeGAN on GitHub; its sha256 is "
    f"{STOCKS_SHA256}), then either set PSG_STOCKS_CSV=/path/to/stock_data.csv or put it at "
    "../shared/data/timegan/stock_data.csv beside this repository"
)


def stocks_csv() -> Path:
    env = os.environ.get("PSG_STOCKS_CSV")
    return Path(env) if env else (REPO_ROOT / STOCKS_CSV).resolve()


MIN_OBSERVED = 0.5  # a window with gaps is kept when at least this fraction of its values is observed


def trainable_with_gaps(windows: np.ndarray) -> np.ndarray:
    """(n,) bool: the (n, T, F) windows a masked GAN can learn from: at least ``MIN_OBSERVED`` of their
    values observed, and every feature observed at some step (a feature never seen gives no signal)."""
    observed = ~np.isnan(windows)
    return (observed.mean(axis=(1, 2)) >= MIN_OBSERVED) & observed.any(axis=1).all(axis=1)


def dataset_windows(
    root: Path, seq_len: int, label_key: str | None, seed: int = 0, keep_gaps: bool = False
) -> WindowSet:
    """Windows (stride 1) of every episode of a psg data set, labelled by ``episode.meta[label_key]``.

    ``keep_gaps`` keeps windows with missing values (NaN) when at least ``MIN_OBSERVED`` of their values
    are observed and every feature is observed somewhere in them; otherwise only complete windows are used.
    """
    ds = psgds.load(root)
    parts, raw_labels = [], []
    for ep in ds.episodes:
        w = psgds.episode_windows([ep.data], seq_len, drop_nan=not keep_gaps).astype(np.float32)  # (n, T, F)
        if keep_gaps and len(w):
            w = w[trainable_with_gaps(w)]
        if not len(w):
            continue
        parts.append(w)
        if label_key is not None:
            if ep.meta.get(label_key) is None:
                raise DataError(
                    f"{root}: episode {ep.index} has no {label_key!r} in its meta (keys: {sorted(ep.meta)})"
                )
            raw_labels += [str(ep.meta[label_key])] * len(w)
    if not parts:
        raise DataError(f"{root}: no episode has a complete window of {seq_len} steps")
    windows = np.concatenate(parts)
    label_names = sorted(set(raw_labels))
    labels = np.asarray([label_names.index(v) for v in raw_labels], dtype=np.int64) if label_key else None
    order = np.random.default_rng(seed).permutation(len(windows))
    names = list(ds.feature_names)
    return WindowSet(
        windows[order],
        names,
        units=[ds.units.get(n, "") for n in names],
        labels=None if labels is None else labels[order],
        label_names=label_names,
        label_key=label_key,
        fps=float(ds.fps),
        groups=ds.groups,
        source=str(root),
        gaps=bool(np.isnan(windows).any()),
    )


def read_npy(path: Path, mmap_mode: str | None = None) -> np.ndarray:
    """A ``.npy`` array, never unpickled; ``DataError`` naming the file otherwise."""
    if not path.is_file():
        raise DataError(f"array file not found: {path}")
    try:
        return load_npy(path, mmap_mode)
    except SourceFileError as e:
        raise DataError(str(e)) from None


def load_windows(
    spec: str,
    seq_len: int,
    *,
    label_key: str | None = None,
    seed: int = 0,
    flag: str = "--data",
    keep_gaps: bool = False,
) -> WindowSet:
    """Resolve a ``--data`` argument (see the module docstring) into windows of ``seq_len`` steps;
    ``flag`` is the option that gave ``spec``, for the error message.

    ``keep_gaps``: a data set's windows with missing values are kept (see :func:`dataset_windows`).
    """
    if spec == "sines":
        return WindowSet(sine_windows(seq_len=seq_len, seed=seed), [f"sine_{i}" for i in range(5)], source="sines")
    if spec == "stocks":
        if not stocks_csv().is_file():
            raise DataError(f"--data stocks: no file at {stocks_csv()}. {STOCKS_HOWTO}")
        ws = csv_windows(stocks_csv(), seq_len, reverse=True, seed=seed)
        ws.source = "stocks"
        return ws
    path = Path(spec)
    if path.is_dir():
        return dataset_windows(path, seq_len, label_key, seed, keep_gaps)
    if path.suffix.lower() == ".csv":
        return csv_windows(path, seq_len, label_column=label_key, seed=seed)
    if path.suffix.lower() == ".npy":
        arr = read_npy(path)
        if arr.ndim != 3:
            raise DataError(f"{path}: expected windows (n, T, F), got shape {arr.shape}")
        if arr.shape[1] != seq_len:
            raise DataError(f"{path}: windows are {arr.shape[1]} steps long, expected {seq_len}")
        return WindowSet(arr.astype(np.float32), [f"f{i}" for i in range(arr.shape[2])], source=str(path))
    raise DataError(f"{flag} {spec!r}: not 'sines', 'stocks', a .csv/.npy file or a data-set directory")
