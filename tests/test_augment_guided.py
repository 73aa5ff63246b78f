"""RGW and SPAWNER: partner choice, consistency of inputs and targets, determinism."""

from __future__ import annotations

import numpy as np
import pytest

import psg.augment as A
from psg._psg_io import dtw


def _windows(seed: int = 0, n: int = 60, length: int = 50, channels: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(0, 0.1, size=(n, length, channels)), axis=1)


def _with_target_copies(x: np.ndarray) -> np.ndarray:
    """Append targets that are exact copies of the inputs: a consistent transform keeps them equal."""
    return np.concatenate([x, x], axis=2)


def test_partners_are_other_members_of_the_same_class_drawn_uniformly():
    labels = np.array([0] * 5 + [1] * 3 + [2])
    counts = np.zeros((9, 9))
    rng = np.random.default_rng(1)
    for _ in range(600):
        partner = A.pick_partners(labels, rng)
        assert partner[8] == -1  # a class of one has nobody to pair with
        ok = partner[:8]
        assert (ok != np.arange(8)).all() and (labels[ok] == labels[:8]).all()
        counts[np.arange(8), ok] += 1
    # Class 0: four candidates each (expected 150), class 1: two (expected 300).
    assert np.abs(counts[:5, :5][~np.eye(5, dtype=bool)] - 150).max() < 50
    assert np.abs(counts[5:8, 5:8][~np.eye(3, dtype=bool)] - 300).max() < 70


def test_overlapping_windows_of_one_episode_are_never_partners():
    labels = np.zeros(12, dtype=int)
    episode = np.array([0] * 6 + [1] * 6)
    start = np.array([0, 1, 2, 60, 61, 62] * 2)
    rule = A.guided.overlap_rule(episode, start, 50)
    for seed in range(30):
        partner = A.pick_partners(labels, np.random.default_rng(seed), rule)
        assert (partner >= 0).all()
        assert not rule(np.arange(12), partner).any()
    lonely = A.pick_partners(
        np.zeros(3, dtype=int), np.random.default_rng(0), A.guided.overlap_rule(np.zeros(3), np.array([0, 1, 2]), 50)
    )
    np.testing.assert_array_equal(lonely, [-1, -1, -1])


def test_reference_compat_reproduces_the_partner_index_bug():
    # Two classes interleaved: the buggy positions land on the other class or on i itself.
    labels = np.array([0, 1] * 20)
    wrong = 0
    for seed in range(20):
        partner = A.pick_partners(labels, np.random.default_rng(seed), reference_compat=True)
        wrong += ((labels[partner] != labels) | (partner == np.arange(40))).sum()
    assert wrong > 0


def test_rgw_retimes_toward_the_prototype_and_keeps_targets_with_inputs():
    x = _windows(1)
    labels = np.arange(60) % 2
    xt = _with_target_copies(x)
    y = A.random_guided_warp(xt, labels, np.random.default_rng(2), dtw_channels=[0, 1, 2])
    assert y.shape == xt.shape
    np.testing.assert_array_equal(y[:, :, :3], y[:, :, 3:])  # one path for all channels
    # Every output step is a convex combination of neighbouring input steps.
    assert (y.min(axis=1) >= xt.min(axis=1) - 1e-12).all()
    assert not np.allclose(y, xt)


def test_rgw_leaves_partnerless_samples_and_identical_pairs_unchanged():
    x = _windows(2, n=3)
    x[1] = x[0]
    y = A.random_guided_warp(x, [0, 0, 1], np.random.default_rng(3))
    np.testing.assert_allclose(y, x, atol=1e-12)


def test_rgw_output_aligns_better_with_its_prototype():
    x = _windows(3, n=40)
    labels = np.zeros(40, dtype=int)
    rng = np.random.default_rng(4)
    partner = A.pick_partners(labels, np.random.default_rng(4))
    y = A.random_guided_warp(x, labels, rng)
    # Same seed -> same partners; the warp moves each sample's timing toward its prototype.
    before = np.array([np.abs(x[i] - x[partner[i]]).sum() for i in range(40)])
    after = np.array([np.abs(y[i] - x[partner[i]]).sum() for i in range(40)])
    assert (after <= before + 1e-9).mean() > 0.8
    assert dtw(y[0], x[partner[0]]) <= dtw(x[0], x[partner[0]]) + 1e-9


def test_spawner_averages_along_dtw_and_is_consistent_across_channels():
    x = _windows(4)
    labels = np.arange(60) % 3
    xt = _with_target_copies(x)
    y = A.spawner(xt, labels, np.random.default_rng(5), sigma=0.0, dtw_channels=[0, 1, 2])
    np.testing.assert_array_equal(y[:, :, :3], y[:, :, 3:])
    y_jit = A.spawner(xt, labels, np.random.default_rng(5))
    np.testing.assert_allclose((y_jit - y).std(), 0.05, rtol=0.05)  # jitter on every output
    # Two identical members: the average along the diagonal path is the sample itself.
    pair = _windows(5, n=2)
    pair[1] = pair[0]
    np.testing.assert_allclose(A.spawner(pair, [0, 0], np.random.default_rng(6), sigma=0.0), pair, atol=1e-12)


def test_spawner_is_seeded_and_rejects_bad_labels_and_tiny_windows():
    x = _windows(6, n=20)
    labels = np.arange(20) % 2
    a = A.spawner(x, labels, np.random.default_rng(7))
    np.testing.assert_array_equal(a, A.spawner(x, labels, np.random.default_rng(7)))
    with pytest.raises(ValueError, match="one label per window"):
        A.spawner(x, labels[:5], np.random.default_rng(0))
    with pytest.raises(ValueError, match="at least 3 steps"):
        A.spawner(x[:, :2], labels, np.random.default_rng(0))
    onehot = np.eye(2)[labels]
    np.testing.assert_array_equal(A.spawner(x, onehot, np.random.default_rng(7)), a)
