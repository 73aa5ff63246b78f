"""Classic time-series augmentation baselines (Iwana & Uchida, PLOS ONE 2021).

Every method maps windows ``(N, T, C)`` of the joint feature vector (inputs and
targets side by side) to new windows of the same shape, seeded by a
``numpy.random.Generator``. The reference sheet's quirks are fixed by default and
reproducible with ``reference_compat=True``.

How a transform treats inputs and targets (the choice made here):

- ``jitter``, ``scaling``: applied element- / channel-wise to every column; each column
  keeps its meaning, it is only perturbed.
- ``rotation`` (sign flip + channel permutation): moving values between columns would
  make a marker column hold a force, so channels are only exchanged inside
  ``rotation_blocks`` (by default the input group, split by unit: pressures among
  pressures, flex among flex) and the targets are left untouched, as the reference
  leaves a class label untouched.
- ``time_warp``, ``rgw``, ``spawner``: time is shared by all columns, so one warp /
  one DTW path per sample re-times inputs and targets together. DTW aligns on
  ``dtw_channels`` (by default the inputs: 90 marker coordinates would otherwise
  dominate the Euclidean cost) and the path is applied to every channel.

Sigmas are the reference's, which are relative to data in [-1, 1]; psg windows are
min-max scaled to [0, 1], so :func:`apply` transforms a [-1, 1] copy and maps back
(``unit_interval=True``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import numpy as np

from .basic import jitter, rotation, rotation_blocks, scaling
from .guided import pick_partners, random_guided_warp, spawner
from .warp import interp_rows, resample_flat, time_warp

METHODS = ("jitter", "scaling", "rotation", "time_warp", "rgw", "spawner")
NEEDS_LABELS = frozenset({"rgw", "spawner"})


@dataclass(frozen=True)
class AugmentContext:
    """What a method may need besides the windows themselves."""

    labels: np.ndarray | None = None  # class of each window (psg: scenario); rgw and spawner need it
    rotation_blocks: Sequence[Sequence[int]] | None = None  # channels rotation may exchange; None = all
    dtw_channels: Sequence[int] | None = None  # channels DTW aligns on; None = all channels
    episode: np.ndarray | None = None  # episode id of each window, to skip overlapping partners
    start: np.ndarray | None = None  # start step of each window in its episode
    unit_interval: bool = True  # data are in [0, 1]: transform a [-1, 1] copy (reference sigmas)
    reference_compat: bool = False  # reproduce the reference code's quirks (sheet section 5)


def context_from_groups(
    feature_names: Sequence[str],
    units: Mapping[str, str],
    groups: Mapping[str, object],
    labels: np.ndarray | None = None,
    episode: np.ndarray | None = None,
    start: np.ndarray | None = None,
) -> AugmentContext:
    """The default context for a dataset's declared groups: rotate inputs within units,
    align DTW on the inputs."""
    pos = {name: i for i, name in enumerate(feature_names)}
    inputs = [pos[name] for name in groups["inputs"]]  # type: ignore[union-attr]
    return AugmentContext(
        labels=labels,
        rotation_blocks=rotation_blocks(feature_names, units, groups, apply_to="inputs"),
        dtw_channels=inputs,
        episode=episode,
        start=start,
    )


def _method(name: str, ctx: AugmentContext) -> Callable[[np.ndarray, np.random.Generator], np.ndarray]:
    compat = ctx.reference_compat
    if name in NEEDS_LABELS and ctx.labels is None:
        raise ValueError(f"{name} needs class labels (AugmentContext.labels); for psg use the scenario")
    table: dict[str, Callable[[np.ndarray, np.random.Generator], np.ndarray]] = {
        "jitter": lambda x, rng: jitter(x, rng),
        "scaling": lambda x, rng: scaling(x, rng),
        "rotation": lambda x, rng: rotation(x, rng, ctx.rotation_blocks, reference_compat=compat),
        "time_warp": lambda x, rng: time_warp(x, rng, reference_compat=compat),
        "rgw": lambda x, rng: random_guided_warp(
            x, ctx.labels, rng, ctx.dtw_channels, episode=ctx.episode, start=ctx.start, reference_compat=compat
        ),
        "spawner": lambda x, rng: spawner(
            x,
            ctx.labels,
            rng,
            dtw_channels=ctx.dtw_channels,
            episode=ctx.episode,
            start=ctx.start,
            reference_compat=compat,
        ),
    }
    if name not in table:
        raise ValueError(f"unknown augmentation {name!r}; choose from {', '.join(METHODS)}")
    return table[name]


def apply(
    name: str,
    x: np.ndarray,
    rng: np.random.Generator | int,
    context: AugmentContext | None = None,
) -> np.ndarray:
    """One augmented copy of the windows ``x`` (N, T, C) with method ``name``."""
    ctx = context or AugmentContext()
    method = _method(name, ctx)
    rng = np.random.default_rng(rng) if not isinstance(rng, np.random.Generator) else rng
    x = np.asarray(x, dtype=np.float64)
    if not ctx.unit_interval:
        return method(x, rng)
    return (method(2.0 * x - 1.0, rng) + 1.0) / 2.0


__all__ = [
    "METHODS",
    "NEEDS_LABELS",
    "AugmentContext",
    "apply",
    "context_from_groups",
    "interp_rows",
    "jitter",
    "pick_partners",
    "random_guided_warp",
    "resample_flat",
    "rotation",
    "rotation_blocks",
    "scaling",
    "spawner",
    "time_warp",
]
