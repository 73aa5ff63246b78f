"""Native DTW (psg._psg_io.dtw / dtw_batch) against dtw-python, a test-only oracle.

dtw-python is GPL-3: it is imported here and nowhere in the package. Its
``symmetric1`` step pattern with a Sakoe-Chiba window and Euclidean cost is the
reference's symmetric DTW (augmentation sheet, sections 3 and 6).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from dtw import dtw as oracle_dtw
from dtw import symmetric1

from psg._psg_io import dtw, dtw_batch


def _walks(rng: np.random.Generator, n: int, length: int, channels: int) -> np.ndarray:
    return np.cumsum(rng.normal(size=(n, length, channels)), axis=1)


def _oracle(prototype: np.ndarray, sample: np.ndarray, window: int):
    # dtw-python aligns x (query) to y (reference): index1 walks x, index2 walks y.
    res = oracle_dtw(
        sample,
        prototype,
        step_pattern=symmetric1,
        window_type="sakoechiba",
        window_args={"window_size": window},
        dist_method="euclidean",
    )
    return res.distance, res.index2, res.index1


@pytest.mark.parametrize(
    ("p_len", "s_len", "channels", "window"),
    [(50, 50, 24, 5), (50, 50, 3, None), (40, 44, 2, 6), (37, 31, 1, 8), (12, 12, 6, 12)],
)
def test_distance_and_path_match_dtw_python(p_len, s_len, channels, window):
    rng = np.random.default_rng(p_len * 100 + s_len + channels)
    protos, samples = _walks(rng, 30, p_len, channels), _walks(rng, 30, s_len, channels)
    band = math.ceil(max(p_len, s_len) / 10) if window is None else window
    for prototype, sample in zip(protos, samples):
        d, p_idx, s_idx = dtw(prototype, sample, window=window, return_path=True)
        d_ref, p_ref, s_ref = _oracle(prototype, sample, band)
        assert d == pytest.approx(d_ref, rel=1e-12)
        np.testing.assert_array_equal(p_idx, p_ref)
        np.testing.assert_array_equal(s_idx, s_ref)
        assert max(p_len, s_len) <= p_idx.size <= p_len + s_len - 1


def test_batch_equals_single_calls_and_flattens_paths():
    rng = np.random.default_rng(3)
    protos, samples = _walks(rng, 25, 50, 4), _walks(rng, 25, 50, 4)
    dist, p_flat, s_flat, offsets = dtw_batch(protos, samples, return_path=True)
    np.testing.assert_array_equal(dist, dtw_batch(protos, samples))
    assert offsets.shape == (26,) and offsets[0] == 0 and offsets[-1] == p_flat.size == s_flat.size
    for k in range(25):
        d, p_idx, s_idx = dtw(protos[k], samples[k], return_path=True)
        assert dist[k] == d
        np.testing.assert_array_equal(p_flat[offsets[k] : offsets[k + 1]], p_idx)
        np.testing.assert_array_equal(s_flat[offsets[k] : offsets[k + 1]], s_idx)


def test_univariate_float32_and_strided_inputs_are_accepted():
    rng = np.random.default_rng(4)
    a = _walks(rng, 1, 30, 3)[0]
    b = _walks(rng, 1, 30, 3)[0]
    expected = dtw(a, b)
    assert dtw(a.astype(np.float32), b.astype(np.float32)) == pytest.approx(expected, rel=1e-6)
    wide = np.repeat(a, 2, axis=1)[:, ::2]  # a non-contiguous view equal to a
    assert not wide.flags.c_contiguous
    assert dtw(wide, b) == expected
    fortran = np.asfortranarray(a)  # contiguous, values in column order: read by index, not by memory
    assert fortran.flags.f_contiguous and not fortran.flags.c_contiguous
    assert dtw(fortran, np.asfortranarray(b)) == expected
    assert dtw(a[:, 0], b[:, 0]) == dtw(a[:, :1], b[:, :1])
    assert dtw([0.0, 1.0, 2.0], [0.0, 0.0, 1.0, 2.0], window=3) == 0.0


def test_bad_inputs_raise_value_errors_that_say_why():
    a = np.zeros((10, 2))
    with pytest.raises(ValueError, match="channel mismatch"):
        dtw(a, np.zeros((10, 3)))
    with pytest.raises(ValueError, match="empty"):
        dtw(np.zeros((0, 2)), a)
    with pytest.raises(ValueError, match="no warping path"):
        dtw(np.zeros((30, 2)), a)  # band ceil(30/10) = 3 < 20
    bad = a.copy()
    bad[4, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite value in the sample at step 4, channel 1"):
        dtw(a, bad)
    with pytest.raises(ValueError, match=r"\(T,\) or \(T, C\)"):
        dtw(np.zeros((2, 3, 4)), a)
    with pytest.raises(ValueError, match=r"\(N, T, C\)"):
        dtw_batch(a, a)
    with pytest.raises(ValueError, match="same N and C"):
        dtw_batch(np.zeros((3, 10, 2)), np.zeros((4, 10, 2)))
    batch = np.zeros((3, 10, 2))
    batch_bad = batch.copy()
    batch_bad[2, 0, 0] = np.inf
    with pytest.raises(ValueError, match="pair 2: non-finite"):
        dtw_batch(batch, batch_bad)
