"""Loading a dataset for training: arrays, per-scenario split, windows, MinMax scaling, selection.

Typical use::

    ds = load("data/psg")
    train, test = split(ds)                      # first 9000 / last 3000 samples per scenario
    scaler = MinMaxScaler().fit(np.concatenate([e.data for e in train]))
    x = episode_windows(train, length=50)        # (n, 50, F), never across an episode boundary
    x = scaler.transform(x)
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from psg.dataset.features import FeatureLayout, LayoutError

from . import files
from .errors import DatasetFormatError


@dataclass
class Episode:
    """One episode: ``data`` (T, F) float64 in feature order, NaN where missing."""

    index: int  # episode_index in the dataset
    data: np.ndarray  # (T, F) float64
    meta: dict[str, Any]  # the index line: scenario, behaviour, actuation, seed, counters, ...
    quality: pa.Table  # frame_index, timestamp, flags, ... (T rows)

    def __len__(self) -> int:
        return len(self.data)

    @property
    def scenario(self) -> str | None:
        return self.meta.get("scenario")

    @property
    def behaviour(self) -> str | None:
        return self.meta.get("behaviour")


@dataclass
class Dataset:
    root: Path
    fps: float
    layout: FeatureLayout
    episodes: list[Episode]
    info: dict[str, Any] = field(default_factory=dict)  # meta/info.json as read

    @property
    def feature_names(self) -> list[str]:
        return list(self.layout.names)

    @property
    def units(self) -> dict[str, str]:
        return dict(self.layout.units)

    @property
    def groups(self) -> dict[str, Any]:
        return self.layout.to_json()["groups"]

    @property
    def scenarios(self) -> list[str]:
        """Scenario labels in order of first appearance."""
        return list(dict.fromkeys(e.meta.get("scenario") for e in self.episodes))

    def columns(self, names: Iterable[str]) -> list[int]:
        return self.layout.index(names)


def load(root: str | Path, *, verify: bool = False) -> Dataset:
    """Read a dataset. ``verify=True`` also checks each file's sha256 against the index."""
    root = Path(root)
    info = files.read_info(root)
    try:
        layout = FeatureLayout.from_json(info)
    except (LayoutError, KeyError, TypeError) as e:
        raise DatasetFormatError(
            files.info_path(root), "groups" if "group" in str(e) else "feature_names", str(e)
        ) from None
    quality_cols = list(info["quality"].get("columns", []))
    episodes = []
    read: dict[str, tuple[np.ndarray, pa.Table]] = {}  # file -> (features, quality): a packed file is read once
    for entry in files.read_index(root):
        rel = str(entry["file"])
        if rel not in read:
            read[rel] = _read_file(root / rel, entry, layout, quality_cols, verify)
        data, quality = read[rel]
        if "row_offset" in entry:  # one of the episodes of a packed file
            lo, n = int(entry["row_offset"]), int(entry["sample_count"])
            if lo < 0 or lo + n > len(data):
                raise DatasetFormatError(
                    root / rel,
                    "row_offset",
                    f"rows {lo}..{lo + n} of episode {entry['episode_index']} are beyond the file's {len(data)} rows",
                )
            data, quality = data[lo : lo + n], quality.slice(lo, n)
        episodes.append(Episode(int(entry["episode_index"]), data, dict(entry), quality))
    return Dataset(root, float(info["fps"]), layout, episodes, info)


def _read_file(
    path: Path, entry: dict[str, Any], layout: FeatureLayout, quality_cols: list[str], verify: bool
) -> tuple[np.ndarray, pa.Table]:
    """One Parquet file of the dataset: features (N, F) float64 in layout order, and its quality columns."""
    if verify and files.sha256_file(path) != entry["sha256"]:
        raise DatasetFormatError(path, "sha256", "file does not match the checksum in meta/episodes.jsonl")
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as e:
        raise DatasetFormatError(path, None, f"unreadable Parquet ({e})") from None
    missing = [c for c in quality_cols + list(layout.names) if c not in table.column_names]
    if missing:
        raise DatasetFormatError(path, missing[0], f"column missing ({len(missing)} missing in all)")
    data = np.column_stack([table.column(n).to_numpy(zero_copy_only=False) for n in layout.names]).astype(
        np.float64, copy=False
    )
    return data, table.select(quality_cols)


# --- selection and split -------------------------------------------------------------------
def _as_set(x: str | Iterable[str] | None) -> set[str] | None:
    if x is None:
        return None
    return {x} if isinstance(x, str) else set(x)


def select(
    ds: Dataset,
    *,
    scenario: str | Iterable[str] | None = None,
    behaviour: str | Iterable[str] | None = None,
    actuation: str | Iterable[str] | None = None,
    complete_only: bool = False,
) -> Dataset:
    """A dataset with only the episodes whose labels match (each filter: one value or several)."""
    sc, be, ac = _as_set(scenario), _as_set(behaviour), _as_set(actuation)

    def keep(e: Episode) -> bool:
        act = e.meta.get("actuation")
        act_name = act.get("pattern") if isinstance(act, Mapping) else act
        return (
            (sc is None or e.meta.get("scenario") in sc)
            and (be is None or e.meta.get("behaviour") in be)
            and (ac is None or act_name in ac)
            and (not complete_only or bool(e.meta.get("complete")))
        )

    return replace(ds, episodes=[e for e in ds.episodes if keep(e)])


def _slice(e: Episode, start: int, stop: int) -> Episode:
    return Episode(
        e.index, e.data[start:stop], {**e.meta, "slice": [start, stop]}, e.quality.slice(start, stop - start)
    )


def _take(episodes: Sequence[Episode], start: int, stop: int) -> list[Episode]:
    """Samples [start, stop) of the concatenation of ``episodes``, as per-episode slices."""
    out, offset = [], 0
    for e in episodes:
        lo, hi = max(start - offset, 0), min(stop - offset, len(e))
        if lo < hi:
            out.append(_slice(e, lo, hi))
        offset += len(e)
    return out


def split(
    ds: Dataset,
    train: int | float = 9000,
    test: int | float | None = 3000,
    *,
    by: str | None = "scenario",
) -> tuple[list[Episode], list[Episode]]:
    """Per group (``by`` label, default the scenario), the first ``train`` samples and the last ``test``.

    The group's episodes are taken in episode order and concatenated; the result is
    per-episode slices, so windows never cross an episode boundary. ``train``/``test``
    are sample counts, or fractions of the group when below 1; ``test=None`` takes
    everything after the training part. ``by=None`` treats the dataset as one group.
    A group shorter than ``train + test`` is an error, not a silent overlap.
    """
    groups: dict[Any, list[Episode]] = {}
    for e in ds.episodes:
        groups.setdefault(e.meta.get(by) if by else None, []).append(e)
    tr, te = [], []
    for key, eps in groups.items():
        total = sum(len(e) for e in eps)
        n_train = int(round(train * total)) if isinstance(train, float) and train < 1 else int(train)
        if test is None:
            n_test = total - n_train
        else:
            n_test = int(round(test * total)) if isinstance(test, float) and test < 1 else int(test)
        if n_train < 0 or n_test < 0 or n_train + n_test > total:
            raise ValueError(
                f"{by or 'dataset'} {key!r} has {total} samples, fewer than train {n_train} + test {n_test}"
            )
        tr += _take(eps, 0, n_train)
        te += _take(eps, total - n_test, total)
    return tr, te


# --- windows ---------------------------------------------------------------------------------
def windows(array: np.ndarray, length: int = 50, stride: int = 1) -> np.ndarray:
    """Sliding windows of a (T, F) array: (n, length, F) with n = (T - length) // stride + 1.

    A read-only view (no copy); ``np.array(...)`` it before writing.
    """
    array = np.asarray(array)
    if array.ndim != 2:
        raise ValueError(f"windows needs a (T, F) array, got shape {array.shape}")
    if length < 1 or stride < 1:
        raise ValueError("length and stride must be >= 1")
    if len(array) < length:
        return np.empty((0, length, array.shape[1]), dtype=array.dtype)
    view = np.lib.stride_tricks.sliding_window_view(array, length, axis=0)  # (T-L+1, F, L)
    return view[::stride].transpose(0, 2, 1)  # (n, L, F)


def episode_windows(
    episodes: Sequence[Episode | np.ndarray], length: int = 50, stride: int = 1, *, drop_nan: bool = True
) -> np.ndarray:
    """Windows of every episode, concatenated (n, L, F); none crosses an episode boundary.

    ``drop_nan`` removes windows that contain a missing value (they would poison a loss).
    """
    parts = [windows(e.data if isinstance(e, Episode) else e, length, stride) for e in episodes]
    if not parts:
        raise ValueError("no episodes to window")
    out = np.concatenate(parts)
    if drop_nan and len(out):
        out = out[~np.isnan(out).any(axis=(1, 2))]
    return out


# --- scaling ---------------------------------------------------------------------------------
class MinMaxScaler:
    """Per-feature min-max scaling to ``feature_range``, fitted on the training split only.

    Works on any array whose last axis is the feature axis ((T, F) or (n, L, F)); NaNs
    are ignored when fitting and stay NaN. ``state_dict`` holds plain lists so it can go
    into a checkpoint loaded with ``torch.load(weights_only=True)`` or into JSON.
    """

    def __init__(self, feature_range: tuple[float, float] = (0.0, 1.0)) -> None:
        self.feature_range = (float(feature_range[0]), float(feature_range[1]))
        self.data_min: np.ndarray | None = None
        self.data_max: np.ndarray | None = None
        self.feature_names: list[str] | None = None

    def fit(self, x: np.ndarray, feature_names: Sequence[str] | None = None) -> MinMaxScaler:
        x = np.asarray(x, dtype=np.float64)
        flat = x.reshape(-1, x.shape[-1])
        if not np.isfinite(flat).any(axis=0).all():
            bad = np.nonzero(~np.isfinite(flat).any(axis=0))[0]
            raise ValueError(f"features {bad.tolist()[:5]} have no finite training value to fit on")
        self.data_min = np.nanmin(flat, axis=0)
        self.data_max = np.nanmax(flat, axis=0)
        self.feature_names = list(feature_names) if feature_names is not None else None
        return self

    def _scale(self) -> tuple[np.ndarray, np.ndarray]:
        if self.data_min is None or self.data_max is None:
            raise RuntimeError("MinMaxScaler is not fitted")
        span = self.data_max - self.data_min
        span = np.where(span > 0, span, 1.0)  # a constant feature maps to the range's low end
        lo, hi = self.feature_range
        return (hi - lo) / span, lo - self.data_min * (hi - lo) / span

    def transform(self, x: np.ndarray) -> np.ndarray:
        scale, offset = self._scale()
        return np.asarray(x, dtype=np.float64) * scale + offset

    def fit_transform(self, x: np.ndarray) -> np.ndarray:
        return self.fit(x).transform(x)

    def inverse_transform(self, x: np.ndarray) -> np.ndarray:
        scale, offset = self._scale()
        return (np.asarray(x, dtype=np.float64) - offset) / scale

    def state_dict(self) -> dict[str, Any]:
        if self.data_min is None or self.data_max is None:
            raise RuntimeError("MinMaxScaler is not fitted")
        return {
            "data_min": self.data_min.tolist(),
            "data_max": self.data_max.tolist(),
            "feature_range": list(self.feature_range),
            "feature_names": self.feature_names,
        }

    @classmethod
    def from_state_dict(cls, state: Mapping[str, Any]) -> MinMaxScaler:
        s = cls(tuple(state["feature_range"]))  # type: ignore[arg-type]
        s.data_min = np.asarray(state["data_min"], dtype=np.float64)
        s.data_max = np.asarray(state["data_max"], dtype=np.float64)
        s.feature_names = state.get("feature_names")
        return s
