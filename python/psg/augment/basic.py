"""Magnitude and channel transforms: jitter, scaling, rotation (Iwana & Uchida 2021).

All take windows ``x`` of shape (N, T, C) and a ``numpy.random.Generator`` and return
a new array of the same shape; the input is never modified. The reference's sigmas
are relative to data scaled to [-1, 1] (see :func:`psg.augment.apply`).
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np


def _check_windows(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 3:
        raise ValueError(f"augmentations take windows (N, T, C), got shape {x.shape}")
    return x


def jitter(x: np.ndarray, rng: np.random.Generator, sigma: float = 0.03) -> np.ndarray:
    """Add i.i.d. N(0, sigma^2) noise to every element."""
    x = _check_windows(x)
    return x + rng.normal(0.0, sigma, size=x.shape)


def scaling(x: np.ndarray, rng: np.random.Generator, sigma: float = 0.1) -> np.ndarray:
    """Multiply each (sample, channel) by one factor ~ N(1, sigma^2), constant over time."""
    x = _check_windows(x)
    factor = rng.normal(1.0, sigma, size=(x.shape[0], x.shape[2]))  # (N, C)
    return x * factor[:, None, :]


def rotation(
    x: np.ndarray,
    rng: np.random.Generator,
    blocks: Sequence[Sequence[int]] | None = None,
    reference_compat: bool = False,
) -> np.ndarray:
    """Random sign flip and channel permutation ("rotation" in the reference; not geometric).

    ``blocks``: lists of channel indices that may be exchanged with each other; every
    channel of a block gets a random sign (p = 1/2) and the block is permuted. Channels
    in no block stay as they are. ``None`` means one block of all channels, as in the
    reference. The permutation is drawn per sample (fix d of the reference sheet, so a
    result does not depend on the batch it came in); ``reference_compat=True`` draws one
    permutation per call and block, as the reference code does.
    """
    x = _check_windows(x)
    n, _, c = x.shape
    if blocks is None:
        blocks = [list(range(c))]
    out = x.copy()
    seen: set[int] = set()
    for block in blocks:
        idx = np.asarray(block, dtype=np.int64)
        if idx.size == 0:
            continue
        if idx.min() < 0 or idx.max() >= c or len(set(idx.tolist())) != idx.size or seen & set(idx.tolist()):
            raise ValueError(f"rotation block {list(block)} must hold distinct channels in [0, {c}) used once")
        seen |= set(idx.tolist())
        sign = rng.choice(np.array([-1.0, 1.0]), size=(n, idx.size))  # (N, k)
        if reference_compat:
            perm = np.broadcast_to(rng.permutation(idx.size), (n, idx.size))
        else:
            perm = np.argsort(rng.random((n, idx.size)), axis=1)  # (N, k), uniform per sample
        source = idx[perm]  # (N, k) original channel feeding each block position
        gathered = np.take_along_axis(x, source[:, None, :], axis=2)  # (N, T, k)
        out[:, :, idx] = sign[:, None, :] * gathered
    return out


def rotation_blocks(
    feature_names: Sequence[str],
    units: Mapping[str, str],
    groups: Mapping[str, object],
    apply_to: str = "inputs",
) -> list[list[int]]:
    """Rotation blocks for a dataset: the ``apply_to`` group's features, split by unit.

    Swapping a force column into a marker column (or a pressure into a flex voltage)
    would make a column mean something other than its name, so channels are only
    exchanged with channels of the same group and unit. ``apply_to`` is ``"inputs"``
    (the default: targets keep their meaning, like the label a classification
    augmenter copies unchanged) or ``"all"`` (inputs and every target sub-group, each
    split by unit).
    """
    pos = {name: i for i, name in enumerate(feature_names)}
    sets: list[list[str]] = []
    if apply_to in ("inputs", "all"):
        sets.append(list(groups["inputs"]))  # type: ignore[arg-type]
    if apply_to == "all":
        sets.extend(list(v) for v in groups["targets"].values())  # type: ignore[union-attr]
    if apply_to not in ("inputs", "all"):
        raise ValueError(f"apply_to must be 'inputs' or 'all', got {apply_to!r}")
    blocks: list[list[int]] = []
    for names in sets:
        by_unit: dict[str, list[int]] = {}
        for name in names:
            by_unit.setdefault(units[name], []).append(pos[name])
        blocks.extend(by_unit.values())
    return blocks
