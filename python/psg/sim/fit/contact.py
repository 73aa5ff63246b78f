"""Tip contact, as measured: the force at equal pressure over an episode (its drift) and
between deflating and inflating (its hysteresis). These are reported from the data; they
become plant keys once the plant carries contact drift and hysteresis (docs/emulator.md)."""

from __future__ import annotations

import numpy as np

from .estimate import Estimate
from .recording import Recording


def force_magnitude(force: np.ndarray) -> np.ndarray:
    return np.sqrt(np.nansum(force**2, axis=1)) if force.shape[1] > 1 else np.abs(force[:, 0])


def identify(rec: Recording) -> list[Estimate]:
    tip = [e for e in rec.of("tip") if e.force is not None]
    if not tip:
        why = "no tip-contact episode with force"
        return [
            Estimate("contact.drift_per_min", None, False, why, written=False),
            Estimate("contact.hysteresis_n", None, False, why, written=False),
        ]
    dt_min = 1.0 / rec.fps / 60.0
    slopes, hyst, n = [], [], 0
    for e in tip:
        f = force_magnitude(e.force)
        p = np.nanmean(e.pressure, axis=1)
        t = np.arange(len(f)) * dt_min
        ok = np.isfinite(f) & np.isfinite(p) & (f > np.nanpercentile(f, 10))
        n += int(ok.sum())
        if ok.sum() < 20:
            continue
        # F ≈ b0 + b1·P + b2·P² + b3·t: b3 is the drift at equal pressure, N/min
        A = np.column_stack([np.ones(ok.sum()), p[ok], p[ok] ** 2, t[ok]])
        coef, *_ = np.linalg.lstsq(A, f[ok], rcond=None)
        slopes.append(coef[3] / max(float(np.mean(f[ok])), 1e-9))
        # hysteresis: residual of the pressure fit while deflating minus while inflating
        dp = np.gradient(p)
        res = f[ok] - A[:, :3] @ np.linalg.lstsq(A[:, :3], f[ok], rcond=None)[0]
        down, up = dp[ok] < -0.5, dp[ok] > 0.5
        if down.sum() > 10 and up.sum() > 10:
            hyst.append(float(np.mean(res[down]) - np.mean(res[up])))
    drift = float(np.mean(slopes)) if slopes else None
    return [
        Estimate(
            "contact.drift_per_min",
            drift,
            drift is not None,
            f"tip force vs pressure² and time, {len(tip)} episode(s), {n} contact samples: relative change of the "
            "force at equal pressure per minute",
            written=False,
        ),
        Estimate(
            "contact.hysteresis_n",
            float(np.mean(hyst)) if hyst else None,
            bool(hyst),
            "tip force while deflating minus while inflating, at equal pressure (residual of a quadratic in pressure)",
            written=False,
        ),
    ]
