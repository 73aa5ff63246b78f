"""From a psg data set to the windows every experiment trains and tests on.

Groups come from the data set (``inputs``, ``targets`` sub-groups); nothing here
knows how many features a robot has. Per scenario the samples are, in time order:

    | fit (Complete; Half = its first half) | validation | ... | test |
    |<----------- train_samples ---------------------->|     |<- test_samples ->|

The test set is the last ``test_samples`` of every scenario and is never seen by a
model, a scaler or early stopping. The validation set is the last ``val_samples`` of
the training samples: real windows, the same for every condition and seed, used only
for early stopping and never trained on (windows straddling its edge are left out, so
no step is shared with a training window).

A window missing an *input* value is dropped and counted by the input that is missing;
a window missing only *target* values (an occluded marker, a stale load cell) is kept:
those values stay NaN and are masked out of the loss and of NRMSE.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

import psg.dataset as psgds
from psg import PsgError
from psg.gan.data import WindowSet


class ExperimentError(PsgError, ValueError):
    """The data set cannot support the requested experiment (the message says why)."""


@dataclass
class Windows:
    """Windows in physical units with where each came from."""

    x: np.ndarray  # (n, T, F) float64, physical units; NaN only in target columns (not observed)
    episode: np.ndarray  # (n,) episode index
    start: np.ndarray  # (n,) first step of the window within its episode
    scenario: np.ndarray  # (n,) scenario name (or "all")
    behaviour: np.ndarray  # (n,) behaviour name, or "" where the data set has none
    position: np.ndarray  # (n,) first step of the window within its scenario's split part (train or test)

    FIELDS = ("x", "episode", "start", "scenario", "behaviour", "position")

    def __len__(self) -> int:
        return len(self.x)

    def take(self, mask: np.ndarray) -> Windows:
        return Windows(*(getattr(self, k)[mask] for k in self.FIELDS))

    def complete(self) -> Windows:
        """Only the windows with every value observed (for the generative models, which take no mask)."""
        return self.take(~np.isnan(self.x).any(axis=(1, 2)))

    @staticmethod
    def concat(parts: list[Windows]) -> Windows:
        return Windows(*(np.concatenate([getattr(p, k) for p in parts]) for k in Windows.FIELDS))


@dataclass
class Prepared:
    feature_names: list[str]  # column order of every window
    units: dict[str, str]  # feature -> unit
    groups: dict[str, Any]  # the data set's declared groups
    input_cols: list[int]  # columns of the "inputs" group
    target_cols: dict[str, list[int]]  # target sub-group -> columns
    fps: float  # sampling rate of the data set
    scaler: psgds.MinMaxScaler  # fitted on the complete training windows only
    train: Windows  # complete training set (Complete)
    half: Windows  # the first half of every scenario's fit samples (Half)
    val: Windows  # real validation windows shared by every condition (early stopping only)
    test: Windows  # the unseen test set
    scenarios: list[str]  # scenario names in data-set order ("all" when unlabelled)
    has_behaviour: bool  # every episode names its behaviour (experiment B needs it)
    # split ("train"/"val"/"test") -> scenario -> input feature -> windows dropped because that input is missing
    dropped: dict[str, dict[str, dict[str, int]]] = field(default_factory=dict)

    def dropped_windows(self, scenario: str | None = None) -> dict[str, int]:
        """Windows dropped for a missing input per split (a window missing several inputs counts once)."""
        return {
            split: sum(v["__windows__"] for s, v in by_s.items() if scenario in (None, s))
            for split, by_s in self.dropped.items()
        }

    def dropped_by_input(self, scenario: str | None = None) -> dict[str, int]:
        """Input feature -> windows that miss it, over every split."""
        out: dict[str, int] = {}
        for by_s in self.dropped.values():
            for s, v in by_s.items():
                if scenario in (None, s):
                    for name, n in v.items():
                        if name != "__windows__":
                            out[name] = out.get(name, 0) + n
        return out

    def window_set(self, w: Windows, label: str | None = None) -> WindowSet:
        """A generative-model training set (psg.train) of these windows, optionally labelled."""
        labels = label_names = None
        if label is not None:
            values = getattr(w, label)
            label_names = sorted(set(values.tolist()))
            labels = np.array([label_names.index(v) for v in values], dtype=np.int64)
        return WindowSet(
            w.x.astype(np.float32),
            list(self.feature_names),
            units=[self.units[n] for n in self.feature_names],
            labels=labels,
            label_names=label_names or [],
            label_key=label,
            fps=self.fps,
            groups=self.groups,
            source="experiment",
            gaps=bool(np.isnan(w.x).any()),
        )


def _windows_of(
    slices: list[psgds.Episode], length: int, stride: int, labelled: bool, input_cols: list[int], names: list[str]
) -> tuple[Windows, dict[str, dict[str, int]]]:
    """The windows of ``slices`` whose inputs are all observed, and per scenario how many were dropped
    (``__windows__``) and for which input (a window counts once per missing input)."""
    parts: list[tuple[np.ndarray, ...]] = []
    dropped: dict[str, dict[str, int]] = {}
    offset_in_part: dict[str, int] = {}  # scenario -> samples of its earlier slices (position of the next one)
    for e in slices:
        scenario = str(e.meta.get("scenario")) if labelled else "all"
        base = offset_in_part.get(scenario, 0)
        offset_in_part[scenario] = base + len(e)
        w = psgds.windows(e.data, length, stride)  # (n, T, F) view
        if not len(w):
            continue
        offset = int(e.meta.get("slice", [0, 0])[0])
        local = stride * np.arange(len(w))
        missing = np.isnan(w[:, :, input_cols]).any(axis=1)  # (n, I): this input is missing somewhere
        keep = ~missing.any(axis=1)
        counts = dropped.setdefault(scenario, {"__windows__": 0})
        counts["__windows__"] += int((~keep).sum())
        for k in np.flatnonzero(missing.any(axis=0)):
            counts[names[input_cols[k]]] = counts.get(names[input_cols[k]], 0) + int(missing[:, k].sum())
        n = int(keep.sum())
        parts.append(
            (
                np.array(w[keep], dtype=np.float64),
                np.full(n, e.index),
                offset + local[keep],
                np.full(n, scenario, dtype=object),
                np.full(n, str(e.meta.get("behaviour") or ""), dtype=object),
                base + local[keep],
            )
        )
    if not parts:
        raise ExperimentError(f"no window of {length} steps with every input observed in this split")
    return Windows(*(np.concatenate(col) for col in zip(*parts))), dropped


def prepare(root: str | Path, cfg: Any) -> Prepared:
    """Load ``root``, split per scenario, window, and fit the scaler on the training windows."""
    ds = psgds.load(root)
    groups = ds.groups
    if not groups.get("inputs") or not groups.get("targets"):
        raise ExperimentError(
            f"{root}: meta/info.json declares no 'inputs' and 'targets' groups; the inference "
            "model needs both (see docs/dataset.md)"
        )
    labelled = all(e.meta.get("scenario") is not None for e in ds.episodes)
    by = "scenario" if labelled else None
    val_samples = int(cfg.val_samples)
    fit_samples = cfg.train_samples - val_samples
    if val_samples < cfg.window or fit_samples < 2 * cfg.window:
        raise ExperimentError(
            f"train_samples {cfg.train_samples} with val_samples {val_samples} leaves no room for "
            f"windows of {cfg.window} steps in both parts"
        )
    try:
        train_eps, test_eps = psgds.split(ds, cfg.train_samples, cfg.test_samples, by=by)
    except ValueError as e:
        raise ExperimentError(f"{root}: {e}; use a smaller preset or --train-samples/--test-samples") from None
    names = ds.feature_names
    input_cols = ds.columns(groups["inputs"])
    region, train_dropped = _windows_of(train_eps, cfg.window, cfg.stride, labelled, input_cols, names)
    test, test_dropped = _windows_of(test_eps, cfg.window, cfg.test_stride, labelled, input_cols, names)
    end = region.position + cfg.window  # one past each window's last step
    train = region.take(end <= fit_samples)
    val = region.take(region.position >= fit_samples)
    half = train.take(train.position + cfg.window <= fit_samples // 2)
    if not len(val) or not len(half):
        raise ExperimentError(f"{root}: no validation or Half window; use larger train_samples/val_samples")
    # val_samples are at the end of the training region; the windows straddling the edge are in neither part.
    scaler = psgds.MinMaxScaler().fit(train.x, names)
    return Prepared(
        feature_names=names,
        units=ds.units,
        groups=groups,
        input_cols=input_cols,
        target_cols={k: ds.columns(v) for k, v in groups["targets"].items()},
        fps=ds.fps,
        scaler=scaler,
        train=train,
        half=half,
        val=val,
        test=test,
        scenarios=[str(s) for s in ds.scenarios] if labelled else ["all"],
        has_behaviour=all(e.meta.get("behaviour") for e in ds.episodes),
        dropped={"train": train_dropped, "test": test_dropped},
    )


def restrict(p: Prepared, scenario: str | None) -> Prepared:
    """The same data limited to one scenario (None: unchanged, i.e. Overall)."""
    if scenario is None:
        return p
    return replace(
        p,
        train=p.train.take(p.train.scenario == scenario),
        half=p.half.take(p.half.scenario == scenario),
        val=p.val.take(p.val.scenario == scenario),
        test=p.test.take(p.test.scenario == scenario),
    )


def first_part(w: Windows, fraction: float) -> Windows:
    """The windows lying in the first ``fraction`` of each scenario's training samples."""
    if fraction >= 1.0:
        return w
    keep = np.zeros(len(w), dtype=bool)
    for s in np.unique(w.scenario):
        idx = np.flatnonzero(w.scenario == s)
        order = idx[np.argsort(w.position[idx], kind="stable")]  # time order within the scenario
        n_keep = max(1, int(round(fraction * len(order))))
        keep[order[:n_keep]] = True
    return w.take(keep)
