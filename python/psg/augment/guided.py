"""Label-guided warps that use DTW: random guided warping (RGW) and SPAWNER.

Labels only decide who may be aligned with whom (for psg: the actuation scenario).
The DTW path is computed on ``dtw_channels`` (the experiment passes the input
channels) and applied to every channel, so inputs and targets stay consistent.

Partners are uniform over the other samples of the same class (fix a of the
reference sheet); ``reference_compat=True`` reproduces the reference's index bug.
Stride-1 windows of one episode overlap, so a partner can be nearly the sample
itself: pass ``episode`` and ``start`` to exclude partners from the same episode
that start fewer than T steps away.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from psg._native import needs_native

from .basic import _check_windows, jitter
from .warp import resample_flat

_MAX_REJECTION_ROUNDS = 8


def dtw_batch(*args, **kwargs):
    """psg._psg_io.dtw_batch, imported on first use: the rest of psg.augment works without the native module."""
    with needs_native("random guided warping and SPAWNER (their DTW)"):
        from psg._psg_io import dtw_batch as native_dtw_batch
    return native_dtw_batch(*args, **kwargs)


def _labels(labels: Sequence[object] | np.ndarray, n: int) -> np.ndarray:
    lab = np.asarray(labels)
    if lab.ndim == 2:  # one-hot, as the reference accepts
        lab = lab.argmax(axis=1)
    if lab.shape != (n,):
        raise ValueError(f"need one label per window: {n} windows, labels of shape {np.shape(labels)}")
    return lab


def pick_partners(
    labels: np.ndarray,
    rng: np.random.Generator,
    forbidden: callable | None = None,
    reference_compat: bool = False,
) -> np.ndarray:
    """For each sample, a uniformly drawn other sample of its class; -1 where none exists.

    ``forbidden(i, j)`` (vectorised over index arrays) marks further excluded pairs.
    """
    n = labels.shape[0]
    partner = np.full(n, -1, dtype=np.int64)
    if reference_compat:
        for i in range(n):
            choices = np.delete(np.arange(n), i)
            positions = np.where(labels[choices] == labels[i])[0]  # the bug: positions used as indices
            if positions.size:
                partner[i] = rng.choice(positions)
        return partner
    for cls in np.unique(labels):
        members = np.flatnonzero(labels == cls)
        k = members.size
        if k < 2:
            continue
        # Draw among the k-1 others: b in [0, k-1), skipping the sample's own slot.
        own = np.arange(k)
        b = rng.integers(0, k - 1, size=k)
        partner[members] = members[b + (b >= own)]
    if forbidden is None:
        return partner
    # Rejection sampling keeps the draw uniform over the allowed partners; the few
    # samples still unlucky after some rounds are resolved by enumerating their options.
    todo = np.flatnonzero((partner >= 0) & forbidden(np.arange(n), np.maximum(partner, 0)))
    for _ in range(_MAX_REJECTION_ROUNDS):
        if todo.size == 0:
            return partner
        members_of = {cls: np.flatnonzero(labels == cls) for cls in np.unique(labels[todo])}
        for i in todo:
            options = members_of[labels[i]]
            j = options[rng.integers(0, options.size)]
            partner[i] = j
        bad = (partner[todo] == todo) | forbidden(todo, partner[todo])
        todo = todo[bad]
    for i in todo:
        options = np.flatnonzero(labels == labels[i])
        options = options[(options != i) & ~forbidden(np.full(options.size, i), options)]
        partner[i] = rng.choice(options) if options.size else -1
    return partner


def overlap_rule(episode: np.ndarray | None, start: np.ndarray | None, length: int):
    """``forbidden(i, j)``: same episode and windows starting fewer than ``length`` steps apart."""
    if episode is None or start is None:
        return None
    episode = np.asarray(episode)
    start = np.asarray(start, dtype=np.int64)

    def forbidden(i: np.ndarray, j: np.ndarray) -> np.ndarray:
        return (episode[i] == episode[j]) & (np.abs(start[i] - start[j]) < length)

    return forbidden


def _dtw_view(x: np.ndarray, dtw_channels: Sequence[int] | None) -> np.ndarray:
    view = x if dtw_channels is None else x[:, :, list(dtw_channels)]
    if view.shape[2] == 0:
        raise ValueError("dtw_channels is empty")
    return np.ascontiguousarray(view)


def random_guided_warp(
    x: np.ndarray,
    labels: Sequence[object] | np.ndarray,
    rng: np.random.Generator,
    dtw_channels: Sequence[int] | None = None,
    window: int | None = None,
    episode: np.ndarray | None = None,
    start: np.ndarray | None = None,
    reference_compat: bool = False,
) -> np.ndarray:
    """Re-time each sample to a random same-class prototype (Iwana & Uchida, ICPR 2020).

    DTW(prototype, sample) with the band ``window`` (None: ceil(T/10)); the sample is
    read along the path (``sample[path_sample]``, L >= T steps) and resampled to T.
    A sample without a partner is returned unchanged. No jitter.
    """
    x = _check_windows(x)
    n, length, _ = x.shape
    lab = _labels(labels, n)
    partner = pick_partners(lab, rng, overlap_rule(episode, start, length), reference_compat)
    out = x.copy()
    has = np.flatnonzero(partner >= 0)
    if has.size == 0:
        return out
    view = _dtw_view(x, dtw_channels)
    _, _, sample_idx, offsets = dtw_batch(view[partner[has]], view[has], window=window, return_path=True)
    owner = np.repeat(has, np.diff(offsets))  # which sample each path step belongs to
    warped = x[owner, sample_idx]  # (M, C): every channel read along the path
    out[has] = resample_flat(warped, offsets, length)
    return out


def spawner(
    x: np.ndarray,
    labels: Sequence[object] | np.ndarray,
    rng: np.random.Generator,
    sigma: float = 0.05,
    dtw_channels: Sequence[int] | None = None,
    window: int | None = None,
    episode: np.ndarray | None = None,
    start: np.ndarray | None = None,
    reference_compat: bool = False,
) -> np.ndarray:
    """SPAWNER (Kamycki et al., Sensors 2020): average a sample with a same-class partner
    along a DTW path forced through a random split point, then jitter.

    Split r ~ UniformInt[1, T-1); DTW of x[:r] and x[r:] separately (band of the full
    T, ceil(T/10) by default), paths concatenated; the aligned points are averaged,
    resampled to T, and N(0, sigma^2) is added to every output (partnerless ones too).
    """
    x = _check_windows(x)
    n, length, _ = x.shape
    if length < 3:
        raise ValueError(f"SPAWNER needs windows of at least 3 steps, got {length}")
    lab = _labels(labels, n)
    split = rng.integers(1, length - 1, size=n)
    partner = pick_partners(lab, rng, overlap_rule(episode, start, length), reference_compat)
    band = math.ceil(length / 10) if window is None else window
    out = x.copy()
    view = _dtw_view(x, dtw_channels)
    # Group by split point so each group is one equal-shape batch of DTWs.
    for r in np.unique(split[partner >= 0]):
        rows = np.flatnonzero((split == r) & (partner >= 0))
        mates = partner[rows]
        halves = [
            dtw_batch(view[rows, lo:hi], view[mates, lo:hi], window=band, return_path=True)[1:]
            for lo, hi in ((0, r), (r, length))
        ]
        (own_a, mate_a, off_a), (own_b, mate_b, off_b) = halves
        len_a, len_b = np.diff(off_a), np.diff(off_b)
        offsets = np.concatenate([[0], np.cumsum(len_a + len_b)])
        # Row k's path: its first-half path, then its second-half path shifted by r.
        dest_a = np.repeat(offsets[:-1] - off_a[:-1], len_a) + np.arange(off_a[-1])
        dest_b = np.repeat(offsets[:-1] + len_a - off_b[:-1], len_b) + np.arange(off_b[-1])
        own_idx = np.empty(offsets[-1], dtype=np.int64)
        mate_idx = np.empty(offsets[-1], dtype=np.int64)
        own_idx[dest_a], own_idx[dest_b] = own_a, own_b + r
        mate_idx[dest_a], mate_idx[dest_b] = mate_a, mate_b + r
        owner = np.repeat(rows, len_a + len_b)
        mate_owner = np.repeat(mates, len_a + len_b)
        mean = 0.5 * (x[owner, own_idx] + x[mate_owner, mate_idx])  # (M, C)
        out[rows] = resample_flat(mean, offsets, length)
    return jitter(out, rng, sigma)
