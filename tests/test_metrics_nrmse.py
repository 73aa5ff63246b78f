"""NRMSE on arrays whose answer is known by hand."""

from __future__ import annotations

import numpy as np
import pytest

from psg.metrics.nrmse import nrmse, nrmse_by_group


def test_known_values():
    truth = np.array([0.0, 1.0, 2.0, 3.0, 4.0])  # range 4
    assert nrmse(truth, truth) == 0.0
    assert nrmse(truth + 1.0, truth) == pytest.approx(25.0)  # RMSE 1 / range 4
    pred = truth.copy()
    pred[0] = 2.0  # one error of 2 among 5: RMSE = sqrt(4/5)
    assert nrmse(pred, truth) == pytest.approx(100 * np.sqrt(0.8) / 4)


def test_range_is_over_the_whole_group_not_per_feature():
    truth = np.zeros((2, 3, 2))
    truth[..., 0] = [[0, 1, 2], [0, 1, 2]]  # range 2
    truth[..., 1] = [[10, 10, 10], [10, 10, 18]]  # range 8; together 0..18
    pred = truth + 0.9
    assert nrmse(pred, truth) == pytest.approx(100 * 0.9 / 18)


def test_by_group_and_scale_invariance():
    rng = np.random.default_rng(0)
    truth = rng.normal(size=(4, 5, 6))
    pred = truth + rng.normal(scale=0.1, size=truth.shape)
    groups = {"force": [0, 1, 2], "markers": [3, 4, 5]}
    got = nrmse_by_group(pred, truth, groups)
    assert got["force"] == pytest.approx(nrmse(pred[..., :3], truth[..., :3]))
    assert set(got) == {"force", "markers"}
    scaled = nrmse_by_group(pred * 7.0 + 3.0, truth * 7.0 + 3.0, groups)  # units do not matter
    assert scaled["markers"] == pytest.approx(got["markers"])


def test_bad_inputs():
    with pytest.raises(ValueError, match="shape"):
        nrmse(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="constant"):
        nrmse(np.zeros(3), np.ones(3))
    with pytest.raises(ValueError, match="finite"):
        nrmse(np.array([np.nan, 1.0]), np.array([0.0, 1.0]))
    with pytest.raises(ValueError, match="empty"):
        nrmse(np.zeros(0), np.zeros(0))
    with pytest.raises(ValueError, match="outside"):
        nrmse_by_group(np.zeros((2, 3)), np.arange(6.0).reshape(2, 3), {"force": [3]})


def test_truth_quality_tells_noise_from_signal():
    from psg.metrics.nrmse import truth_quality

    rng = np.random.default_rng(1)
    t = np.arange(40) / 10.0
    noise = rng.normal(scale=0.05, size=(200, 40, 3))  # (N, T, F), like a load cell in free bending
    q = truth_quality(noise)
    assert q["noise_std"] == pytest.approx(0.05, rel=0.1) and q["signal_to_noise"] < 1 and not q["meaningful"]
    assert q["floor_nrmse"] == pytest.approx(100 * q["noise_std"] / q["range"])
    # A slow 5 N oscillation under the same noise: the noise estimate stays put, the signal dominates.
    phase = rng.uniform(0, 2 * np.pi, size=(200, 1, 1))
    loaded = 5.0 * np.sin(0.5 * t[None, :, None] + phase) + noise
    q = truth_quality(loaded)
    assert q["noise_std"] == pytest.approx(0.05, rel=0.15)
    assert q["signal_std"] == pytest.approx(5.0 / np.sqrt(2), rel=0.1) and q["meaningful"]
    assert q["constant_nrmse"] == pytest.approx(100 * loaded.std(axis=(0, 1)).mean() / q["range"], rel=0.05)
    assert truth_quality(np.ones((3, 4, 2)))["signal_to_noise"] == 0.0
    # Two recordings of noise whose sensor offsets differ: across them the offset looks like signal,
    # within each episode it is not.
    offset = noise + np.where(np.arange(200) < 100, -0.2, 0.2)[:, None, None]
    episode = (np.arange(200) >= 100).astype(int)
    assert truth_quality(offset)["meaningful"] and not truth_quality(offset, episode)["meaningful"]
    with pytest.raises(ValueError, match="one id per window"):
        truth_quality(offset, episode[:10])
    with pytest.raises(ValueError, match="T >= 3"):
        truth_quality(np.zeros((3, 2, 2)))


def test_missing_truth_is_left_out_and_counted():
    from psg.metrics.nrmse import observed_count

    truth = np.array([0.0, 1.0, np.nan, 3.0, 4.0])
    pred = np.array([1.0, 1.0, 123.0, 3.0, 4.0])  # the value at the missing step is ignored
    assert nrmse(pred, truth) == pytest.approx(100 * np.sqrt(1 / 4) / 4)
    assert nrmse(pred[[0, 1, 3, 4]], truth[[0, 1, 3, 4]]) == nrmse(pred, truth)
    w = np.zeros((2, 3, 3))
    w[0, 1, 2] = np.nan
    assert observed_count(w, {"a": [0, 1], "b": [2]}) == {"a": 12, "b": 5}
    with pytest.raises(ValueError, match="no ground-truth value is observed"):
        nrmse(np.zeros(2), np.full(2, np.nan))
    with pytest.raises(ValueError, match="where the truth is observed"):
        nrmse(np.array([np.nan, 1.0]), np.array([0.0, 1.0]))


def test_truth_quality_leaves_missing_values_out():
    from psg.metrics.nrmse import truth_quality

    rng = np.random.default_rng(2)
    t = np.arange(40) / 10.0
    phase = rng.uniform(0, 2 * np.pi, size=(100, 1, 1))
    loaded = 5.0 * np.sin(0.5 * t[None, :, None] + phase) + rng.normal(scale=0.05, size=(100, 40, 2))
    gappy = loaded.copy()
    gappy[::2, 10:14, 1] = np.nan  # an occluded coordinate in every other window
    full, part = truth_quality(loaded), truth_quality(gappy)
    assert part["noise_std"] == pytest.approx(full["noise_std"], rel=0.1)
    assert part["signal_std"] == pytest.approx(full["signal_std"], rel=0.05) and part["meaningful"]
    with pytest.raises(ValueError, match="no observed value"):
        truth_quality(np.where(np.arange(2) == 1, np.nan, loaded))
