"""Time warp (cubic-spline warp of the time axis) and the resampling helpers it
shares with the DTW-guided methods.

The warp is one curve per sample, shared by every channel, so inputs and targets
stay synchronised: a force still belongs to the flex reading at the same step. The
reference draws one curve per channel (channels de-synchronise); that is
``per_channel=True``.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from .basic import _check_windows


def interp_rows(t: np.ndarray, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """Row-wise ``np.interp``: ``out[n, :, c] = np.interp(t, xp[n], fp[n, :, c])``.

    ``t`` (Q,), ``xp`` (N, T) non-decreasing per row, ``fp`` (N, T, C) -> (N, Q, C).
    Outside ``xp`` the edge values are held, as ``np.interp`` does.
    """
    n, length = xp.shape
    # Index of the last knot <= t (as np.interp), clamped so that j+1 exists.
    j = (xp[:, None, :] <= t[None, :, None]).sum(axis=2) - 1  # (N, Q)
    j = np.clip(j, 0, length - 2)
    x0 = np.take_along_axis(xp, j, axis=1)  # (N, Q)
    x1 = np.take_along_axis(xp, j + 1, axis=1)
    span = x1 - x0
    frac = np.divide(t[None, :] - x0, span, out=np.zeros_like(x0), where=span > 0)
    frac = np.clip(frac, 0.0, 1.0)  # holds edge values outside [xp[0], xp[-1]]
    rows = np.arange(n)[:, None]
    y0 = fp[rows, j]  # (N, Q, C)
    y1 = fp[rows, j + 1]
    out = y0 + frac[:, :, None] * (y1 - y0)
    # At or past the last knot np.interp returns the last value, even after a run of
    # repeated knots (a clipped warp ends in one).
    past_end = t[None, :] >= xp[:, -1:]  # (N, Q)
    return np.where(past_end[:, :, None], fp[:, -1:, :], out)


def resample_flat(values: np.ndarray, offsets: np.ndarray, length: int) -> np.ndarray:
    """Resample concatenated variable-length series to ``length`` steps each.

    ``values`` (M, C) holds series k at ``values[offsets[k]:offsets[k+1]]``; each is
    evaluated linearly at positions linspace(0, L_k - 1, length), which is the
    reference's ``np.interp(arange(T), linspace(0, T-1, L_k), series)``. -> (N, length, C)
    """
    offsets = np.asarray(offsets, dtype=np.int64)
    lengths = np.diff(offsets)  # (N,)
    if np.any(lengths < 1):
        raise ValueError("every series needs at least one step")
    u = np.linspace(0.0, 1.0, length)  # (length,)
    pos = u[None, :] * (lengths[:, None] - 1)  # (N, length), in [0, L_k - 1]
    lo = np.floor(pos).astype(np.int64)
    lo = np.minimum(lo, np.maximum(lengths[:, None] - 2, 0))
    frac = pos - lo
    hi = np.minimum(lo + 1, lengths[:, None] - 1)
    base = offsets[:-1, None]
    y0 = values[base + lo]  # (N, length, C)
    y1 = values[base + hi]
    return y0 + frac[:, :, None] * (y1 - y0)


def warp_curves(rng: np.random.Generator, n: int, length: int, sigma: float, knot: int, monotone: bool) -> np.ndarray:
    """``n`` warp curves (n, length): sample positions that output steps 0..T-1 read from."""
    steps = np.arange(length, dtype=np.float64)
    knots = np.linspace(0.0, length - 1.0, knot + 2)  # interior knots + both ends
    factors = rng.normal(1.0, sigma, size=(n, knot + 2))  # (n, knot+2)
    curves = CubicSpline(knots, (knots[None, :] * factors).T, axis=0)(steps).T  # (n, T)
    last = curves[:, -1:]
    # A curve ending at <= 0 cannot be rescaled to end at T-1; use the identity then.
    bad = ~(last > 0)
    curves = np.where(bad, steps[None, :], curves * (length - 1.0) / np.where(bad, 1.0, last))
    curves = np.clip(curves, 0.0, length - 1.0)
    if monotone:
        # 71 % of raw curves are not monotone (reference sheet, quirk c); np.interp
        # needs increasing abscissae, so take the running maximum.
        curves = np.maximum.accumulate(curves, axis=1)
    return curves


def time_warp(
    x: np.ndarray,
    rng: np.random.Generator,
    sigma: float = 0.2,
    knot: int = 4,
    per_channel: bool = False,
    reference_compat: bool = False,
) -> np.ndarray:
    """Warp the time axis with a random smooth curve (cubic spline through ``knot`` + 2 points).

    u = linspace(0, T-1, knot+2), r ~ N(1, sigma^2); w = CubicSpline(u, u * r) at 0..T-1,
    rescaled to end at T-1 and clipped to [0, T-1]; output(t) is the series linearly
    interpolated with sample positions w, read at t (the reference's inverse warp).
    The curve is made monotone by a running maximum; ``reference_compat=True`` keeps
    the raw curve and the reference's per-channel ``np.interp`` (implies ``per_channel``).
    """
    x = _check_windows(x)
    n, length, c = x.shape
    if length < 2:
        return x.copy()
    steps = np.arange(length, dtype=np.float64)
    if reference_compat:
        curves = warp_curves(rng, n * c, length, sigma, knot, monotone=False).reshape(n, c, length)
        out = np.empty_like(x)
        for i in range(n):
            for ch in range(c):
                out[i, :, ch] = np.interp(steps, curves[i, ch], x[i, :, ch])
        return out
    if per_channel:
        curves = warp_curves(rng, n * c, length, sigma, knot, monotone=True)  # (N*C, T)
        flat = x.transpose(0, 2, 1).reshape(n * c, length, 1)  # (N*C, T, 1)
        return interp_rows(steps, curves, flat).reshape(n, c, length).transpose(0, 2, 1)
    curves = warp_curves(rng, n, length, sigma, knot, monotone=True)  # (N, T)
    return interp_rows(steps, curves, x)
