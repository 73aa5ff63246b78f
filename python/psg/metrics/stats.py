"""Cheap, deterministic similarity scores (no training; 0 = identical statistics, larger = worse).

These are our own definitions, stated here; they are in the spirit of the Diffusion-TS/TSGBench scores of
the same names but not numerically comparable with their tables.

* marginal: per feature, the total-variation distance between histograms of all values (bins from the
  real data's range), averaged over features. In [0, 1].
* autocorrelation: per feature, the mean over windows of the autocorrelation at lags 1..T-1 (each window
  centred on its own mean), then the mean absolute difference between real and synthetic.
* correlation: the Pearson correlation matrix of the features over all (window, step) samples; the mean
  absolute difference over the pairs above the diagonal (0 when F = 1).
"""

from __future__ import annotations

import numpy as np


def _pair(real: np.ndarray, synthetic: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r, s = np.asarray(real, dtype=np.float64), np.asarray(synthetic, dtype=np.float64)
    if r.ndim != 3 or r.shape[1:] != s.shape[1:]:
        raise ValueError(f"need two window arrays (n, T, F) of equal T and F, got {r.shape} and {s.shape}")
    return r, s


def marginal_score(real: np.ndarray, synthetic: np.ndarray, bins: int = 20) -> float:
    r, s = _pair(real, synthetic)
    tv = []
    for f in range(r.shape[2]):
        lo, hi = r[..., f].min(), r[..., f].max()
        edges = np.linspace(lo, hi if hi > lo else lo + 1.0, bins + 1)
        # Synthetic values outside the real range land in the end bins, so they still count.
        p = np.histogram(np.clip(r[..., f], edges[0], edges[-1]), edges)[0] / r[..., f].size
        q = np.histogram(np.clip(s[..., f], edges[0], edges[-1]), edges)[0] / s[..., f].size
        tv.append(0.5 * np.abs(p - q).sum())
    return float(np.mean(tv))


def mean_autocorrelation(x: np.ndarray) -> np.ndarray:
    """(T-1, F): autocorrelation at lags 1..T-1, per feature, averaged over windows."""
    c = x - x.mean(axis=1, keepdims=True)  # (n, T, F)
    var = (c**2).sum(axis=1)  # (n, F)
    T = x.shape[1]
    acf = np.stack([(c[:, k:] * c[:, : T - k]).sum(axis=1) for k in range(1, T)], axis=1)  # (n, T-1, F)
    acf = np.divide(acf, var[:, None, :], out=np.zeros_like(acf), where=var[:, None, :] > 1e-12)
    return acf.mean(axis=0)


def autocorrelation_score(real: np.ndarray, synthetic: np.ndarray) -> float:
    r, s = _pair(real, synthetic)
    if r.shape[1] < 2:
        return 0.0
    return float(np.abs(mean_autocorrelation(r) - mean_autocorrelation(s)).mean())


def correlation_score(real: np.ndarray, synthetic: np.ndarray) -> float:
    r, s = _pair(real, synthetic)
    n_feat = r.shape[2]
    if n_feat < 2:
        return 0.0

    def corr(x: np.ndarray) -> np.ndarray:
        flat = x.reshape(-1, n_feat)
        std = flat.std(axis=0)
        z = (flat - flat.mean(axis=0)) / np.where(std > 1e-12, std, 1.0)
        return (z.T @ z) / len(flat)  # constant features correlate 0 with everything

    upper = np.triu_indices(n_feat, k=1)
    return float(np.abs(corr(r)[upper] - corr(s)[upper]).mean())
