"""From a psg data set to the windows every experiment trains and tests on.

Groups come from the data set (``inputs``, ``targets`` sub-groups); nothing here
knows how many features a robot has. The test set is the last ``test_samples`` of
every scenario and is never seen by a model, a scaler or an early-stopping split.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

import psg.dataset as psgds
from psg.gan.data import WindowSet
from psg import PsgError


class ExperimentError(PsgError, ValueError):
    """The data set cannot support the requested experiment (the message says why)."""


@dataclass
class Windows:
    """Windows in physical units with where each came from."""

    x: np.ndarray  # (n, T, F) float64, physical units
    episode: np.ndarray  # (n,) episode index
    start: np.ndarray  # (n,) first step of the window within its episode
    scenario: np.ndarray  # (n,) scenario name (or "all")
    behaviour: np.ndarray  # (n,) behaviour name, or "" where the data set has none

    def __len__(self) -> int:
        return len(self.x)

    def take(self, mask: np.ndarray) -> "Windows":
        return Windows(self.x[mask], self.episode[mask], self.start[mask], self.scenario[mask], self.behaviour[mask])

    @staticmethod
    def concat(parts: list["Windows"]) -> "Windows":
        return Windows(*(np.concatenate([getattr(p, k) for p in parts]) for k in
                         ("x", "episode", "start", "scenario", "behaviour")))


@dataclass
class Prepared:
    feature_names: list[str]  # column order of every window
    units: dict[str, str]  # feature -> unit
    groups: dict[str, Any]  # the data set's declared groups
    input_cols: list[int]  # columns of the "inputs" group
    target_cols: dict[str, list[int]]  # target sub-group -> columns
    fps: float  # sampling rate of the data set
    scaler: psgds.MinMaxScaler  # fitted on the complete training windows only
    train: Windows  # complete training set
    half: Windows  # the first half of every scenario's training samples
    test: Windows  # the unseen test set
    scenarios: list[str]  # scenario names in data-set order ("all" when unlabelled)
    has_behaviour: bool  # every episode names its behaviour (experiment B needs it)
    dropped: dict[str, int] = field(default_factory=dict)  # "train"/"test" -> windows dropped for a missing value

    def window_set(self, w: Windows, label: str | None = None) -> WindowSet:
        """A generative-model training set (psg.train) of these windows, optionally labelled."""
        labels = label_names = None
        if label is not None:
            values = getattr(w, label)
            label_names = sorted(set(values.tolist()))
            labels = np.array([label_names.index(v) for v in values], dtype=np.int64)
        return WindowSet(w.x.astype(np.float32), list(self.feature_names),
                         units=[self.units[n] for n in self.feature_names], labels=labels,
                         label_names=label_names or [], label_key=label, fps=self.fps, groups=self.groups,
                         source="experiment")


def _windows_of(slices: list[psgds.Episode], length: int, stride: int, labelled: bool) -> tuple[Windows, int]:
    """The complete windows of ``slices`` and how many were dropped for a missing value."""
    xs, eps, starts, scen, beh = [], [], [], [], []
    dropped = 0
    for e in slices:
        w = psgds.windows(e.data, length, stride)  # (n, T, F) view
        if not len(w):
            continue
        offset = int(e.meta.get("slice", [0, 0])[0])
        start = offset + stride * np.arange(len(w))
        keep = ~np.isnan(w).any(axis=(1, 2))
        dropped += int((~keep).sum())
        xs.append(np.array(w[keep], dtype=np.float64))
        eps.append(np.full(keep.sum(), e.index))
        starts.append(start[keep])
        scen.append(np.full(keep.sum(), str(e.meta.get("scenario")) if labelled else "all", dtype=object))
        beh.append(np.full(keep.sum(), str(e.meta.get("behaviour") or ""), dtype=object))
    if not xs:
        raise ExperimentError(f"no complete window of {length} steps in this split")
    return Windows(np.concatenate(xs), np.concatenate(eps), np.concatenate(starts),
                   np.concatenate(scen), np.concatenate(beh)), dropped


def prepare(root: str | Path, cfg: Any) -> Prepared:
    """Load ``root``, split per scenario, window, and fit the scaler on the training windows."""
    ds = psgds.load(root)
    groups = ds.groups
    if not groups.get("inputs") or not groups.get("targets"):
        raise ExperimentError(f"{root}: meta/info.json declares no 'inputs' and 'targets' groups; the inference "
                              "model needs both (see docs/dataset.md)")
    labelled = all(e.meta.get("scenario") is not None for e in ds.episodes)
    by = "scenario" if labelled else None
    try:
        train_eps, test_eps = psgds.split(ds, cfg.train_samples, cfg.test_samples, by=by)
        half_eps, _ = psgds.split(ds, cfg.train_samples // 2, cfg.test_samples, by=by)
    except ValueError as e:
        raise ExperimentError(f"{root}: {e}; use a smaller preset or --train-samples/--test-samples") from None
    train, train_dropped = _windows_of(train_eps, cfg.window, cfg.stride, labelled)
    half, _ = _windows_of(half_eps, cfg.window, cfg.stride, labelled)
    test, test_dropped = _windows_of(test_eps, cfg.window, cfg.test_stride, labelled)
    names = ds.feature_names
    scaler = psgds.MinMaxScaler().fit(train.x, names)
    return Prepared(
        feature_names=names, units=ds.units, groups=groups, input_cols=ds.columns(groups["inputs"]),
        target_cols={k: ds.columns(v) for k, v in groups["targets"].items()}, fps=ds.fps, scaler=scaler,
        train=train, half=half, test=test,
        scenarios=[str(s) for s in ds.scenarios] if labelled else ["all"],
        has_behaviour=all(e.meta.get("behaviour") for e in ds.episodes),
        dropped={"train": train_dropped, "test": test_dropped},
    )


def restrict(p: Prepared, scenario: str | None) -> Prepared:
    """The same data limited to one scenario (None: unchanged, i.e. Overall)."""
    if scenario is None:
        return p
    return replace(p, train=p.train.take(p.train.scenario == scenario), half=p.half.take(p.half.scenario == scenario),
                   test=p.test.take(p.test.scenario == scenario))


def first_part(w: Windows, fraction: float) -> Windows:
    """The windows lying in the first ``fraction`` of each scenario's training samples."""
    if fraction >= 1.0:
        return w
    keep = np.zeros(len(w), dtype=bool)
    for s in np.unique(w.scenario):
        idx = np.flatnonzero(w.scenario == s)
        # Training samples of a scenario are consecutive slices; order windows by (episode, start).
        order = idx[np.lexsort((w.start[idx], w.episode[idx]))]
        n_keep = max(1, int(round(fraction * len(order))))
        keep[order[:n_keep]] = True
    return w.take(keep)
