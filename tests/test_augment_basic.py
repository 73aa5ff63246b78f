"""Jitter, scaling, rotation and time warp: shapes, seeds, statistics, monotone warps."""

from __future__ import annotations

import numpy as np
import pytest

import psg.augment as A
from psg.augment.warp import warp_curves


def _windows(seed: int = 0, n: int = 64, length: int = 50, channels: int = 6) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(0, 0.05, size=(n, length, channels)), axis=1)


LABELS = np.arange(64) % 3
CTX = A.AugmentContext(labels=LABELS, dtw_channels=[0, 1, 2], unit_interval=False)


@pytest.mark.parametrize("name", A.METHODS)
def test_every_method_keeps_shape_leaves_input_alone_and_is_seeded(name):
    x = _windows()
    before = x.copy()
    y1 = A.apply(name, x, 7, CTX)
    y2 = A.apply(name, x, np.random.default_rng(7), CTX)
    y3 = A.apply(name, x, 8, CTX)
    assert y1.shape == x.shape and y1.dtype == np.float64
    np.testing.assert_array_equal(x, before)
    np.testing.assert_array_equal(y1, y2)
    assert not np.array_equal(y1, y3)
    assert np.isfinite(y1).all()


def test_jitter_adds_zero_mean_noise_of_the_given_sigma():
    x = _windows(n=400)
    noise = A.jitter(x, np.random.default_rng(1)) - x
    assert abs(noise.mean()) < 3 * 0.03 / np.sqrt(noise.size)
    assert noise.std() == pytest.approx(0.03, rel=0.02)
    assert abs(np.corrcoef(noise[:, 1:].ravel(), noise[:, :-1].ravel())[0, 1]) < 0.02  # white


def test_apply_on_unit_interval_data_uses_the_reference_sigma_on_a_minus_one_one_copy():
    x = np.full((300, 50, 4), 0.5)
    noise = A.apply("jitter", x, 2, A.AugmentContext()) - x
    assert noise.std() == pytest.approx(0.015, rel=0.03)  # sigma 0.03 on a range of 2


def test_scaling_is_one_factor_per_sample_and_channel():
    x = _windows(n=500) + 1.0  # keep away from zero so the ratio is defined
    ratio = A.scaling(x, np.random.default_rng(3)) / x
    np.testing.assert_allclose(ratio, ratio[:, :1, :].repeat(x.shape[1], axis=1), rtol=1e-12)
    assert ratio[:, 0].mean() == pytest.approx(1.0, abs=0.01)
    assert ratio[:, 0].std() == pytest.approx(0.1, rel=0.05)


def test_rotation_flips_and_permutes_only_inside_blocks_and_per_sample():
    x = _windows(n=200)
    blocks = [[0, 1, 2], [4, 5]]
    y = A.rotation(x, np.random.default_rng(4), blocks)
    np.testing.assert_array_equal(y[:, :, 3], x[:, :, 3])  # in no block: untouched
    perms = set()
    for i in range(x.shape[0]):
        for block in blocks:
            sources = []
            for ch in block:
                match = [s for s in block for sign in (1, -1) if np.array_equal(y[i, :, ch], sign * x[i, :, s])]
                assert len(match) == 1, "every output channel is +-1 times one channel of its block"
                sources.append(match[0])
            assert sorted(sources) == sorted(block)
            if block == blocks[0]:
                perms.add(tuple(sources))
    assert len(perms) == 6  # per-sample permutations: all 3! orders occur
    signs = np.sign(y[:, -1, :3] * x[:, -1, :3].max())  # any sign pattern occurs
    assert (signs < 0).any() and (signs > 0).any()


def test_rotation_reference_compat_shares_one_permutation_per_call():
    x = _windows(n=50)
    y = A.rotation(x, np.random.default_rng(5), reference_compat=True)
    mags = np.abs(y[:, -1, :])
    order = [np.argmin(np.abs(np.abs(x[:, -1, :]) - mags[:, [c]]).sum(axis=0)) for c in range(6)]
    for c, src in enumerate(order):
        np.testing.assert_allclose(np.abs(y[:, :, c]), np.abs(x[:, :, src]))


def test_rotation_blocks_follow_groups_and_units():
    names = ["p1", "p2", "f1", "f2", "force", "m1"]
    units = {"p1": "kPa", "p2": "kPa", "f1": "V", "f2": "V", "force": "N", "m1": "mm"}
    groups = {"inputs": ["p1", "p2", "f1", "f2"], "targets": {"force": ["force"], "markers": ["m1"]}}
    assert A.rotation_blocks(names, units, groups) == [[0, 1], [2, 3]]
    assert A.rotation_blocks(names, units, groups, apply_to="all") == [[0, 1], [2, 3], [4], [5]]
    with pytest.raises(ValueError, match="apply_to"):
        A.rotation_blocks(names, units, groups, apply_to="targets")
    with pytest.raises(ValueError, match="distinct channels"):
        A.rotation(_windows(), np.random.default_rng(0), [[0, 0]])


def test_time_warp_curves_are_monotone_and_span_the_window():
    curves = warp_curves(np.random.default_rng(6), 2000, 50, sigma=0.2, knot=4, monotone=True)
    assert (np.diff(curves, axis=1) >= 0).all()
    np.testing.assert_allclose(curves[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(curves[:, -1], 49.0)
    raw = warp_curves(np.random.default_rng(6), 2000, 50, sigma=0.2, knot=4, monotone=False)
    assert (np.diff(raw, axis=1) < 0).any(axis=1).mean() > 0.1  # the reference's quirk is real


def test_time_warp_is_one_warp_for_all_channels_and_keeps_order():
    ramp = np.broadcast_to(np.arange(50.0)[None, :, None], (100, 50, 3)).copy()
    y = A.time_warp(ramp, np.random.default_rng(7))
    assert (np.diff(y, axis=1) >= -1e-12).all()  # a monotone warp of a ramp stays sorted
    np.testing.assert_array_equal(y[:, :, 0], y[:, :, 2])  # channels stay synchronised
    assert np.abs(y - ramp).max() > 1.0  # and it really warps
    x = _windows()
    y = A.time_warp(x, np.random.default_rng(8))
    assert (y.min(axis=1) >= x.min(axis=1) - 1e-12).all() and (y.max(axis=1) <= x.max(axis=1) + 1e-12).all()
    per_channel = A.time_warp(ramp, np.random.default_rng(7), per_channel=True)
    assert not np.array_equal(per_channel[:, :, 0], per_channel[:, :, 2])
    compat = A.time_warp(x, np.random.default_rng(7), reference_compat=True)
    assert compat.shape == x.shape


def test_interpolation_helpers_match_numpy_interp():
    rng = np.random.default_rng(9)
    xp = np.maximum.accumulate(np.clip(rng.uniform(-3, 52, (7, 50)), 0, 49), axis=1)
    xp[:, 3] = xp[:, 2]  # repeated abscissae, as a running max makes them
    fp = rng.normal(size=(7, 50, 2))
    t = np.arange(50.0)
    ref = np.stack([np.stack([np.interp(t, xp[i], fp[i, :, c]) for c in range(2)], -1) for i in range(7)])
    np.testing.assert_allclose(A.interp_rows(t, xp, fp), ref, atol=1e-12)
    lengths = np.array([50, 63, 1, 99])
    offsets = np.concatenate([[0], np.cumsum(lengths)])
    values = rng.normal(size=(offsets[-1], 2))
    out = A.resample_flat(values, offsets, 50)
    for k, n in enumerate(lengths):
        seg = values[offsets[k] : offsets[k + 1]]
        grid = np.linspace(0, 49, n) if n > 1 else np.zeros(1)
        expect = np.stack([np.interp(t, grid, seg[:, c]) for c in range(2)], -1)
        np.testing.assert_allclose(out[k], expect, atol=1e-12)


def test_bad_inputs_are_rejected_clearly():
    with pytest.raises(ValueError, match=r"\(N, T, C\)"):
        A.jitter(np.zeros((50, 3)), np.random.default_rng(0))
    with pytest.raises(ValueError, match="unknown augmentation"):
        A.apply("mixup", _windows(), 0)
    with pytest.raises(ValueError, match="needs class labels"):
        A.apply("rgw", _windows(), 0)
