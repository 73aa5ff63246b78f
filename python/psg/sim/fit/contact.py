"""Tip contact, as measured: how the force and the flex reading at equal pressure change over
an episode (the contact's drift), and the force while deflating against inflating at equal
pressure (the hysteresis). The same measures, taken on the re-emulated episodes, fit the
plant's ``[wear]`` and ``[hysteresis]`` keys (:mod:`.refine`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .estimate import Estimate


def force_magnitude(force: np.ndarray) -> np.ndarray:
    return np.sqrt(np.nansum(force**2, axis=1)) if force.shape[1] > 1 else np.abs(force[:, 0])


@dataclass
class ContactMeasures:
    """Pooled over the tip episodes given (None where too few samples)."""

    force_drift_per_min: float | None  # relative change of the force at equal pressure per minute
    flex_drift_v_per_min: float | None  # change of the flex reading at equal pressure, V per minute
    hysteresis_n: float | None  # force while deflating minus while inflating at equal pressure, N
    samples: int  # contact samples used


def measure(episodes: list[tuple[np.ndarray, np.ndarray, np.ndarray]], fps: float) -> ContactMeasures:
    """``episodes``: per tip episode (pressure (T, C), flex (T, C), force (T, K))."""
    dt_min = 1.0 / fps / 60.0
    f_drift, v_drift, hyst, n = [], [], [], 0
    for pressure, flex, force in episodes:
        f = force_magnitude(force)
        p = np.nanmean(pressure, axis=1)
        v = np.nanmean(flex, axis=1)
        t = np.arange(len(f)) * dt_min
        ok = np.isfinite(f) & np.isfinite(p) & np.isfinite(v) & (f > np.nanpercentile(f, 10))
        if ok.sum() < 20:
            continue
        n += int(ok.sum())
        # y ≈ b0 + b1·P + b2·P² + b3·t: b3 is the drift at equal pressure
        A = np.column_stack([np.ones(ok.sum()), p[ok], p[ok] ** 2, t[ok]])
        cf, *_ = np.linalg.lstsq(A, f[ok], rcond=None)
        f_drift.append(cf[3] / max(float(np.mean(f[ok])), 1e-9))
        cv, *_ = np.linalg.lstsq(A, v[ok], rcond=None)
        v_drift.append(cv[3])
        # hysteresis: the residual of the (drift-aware) fit while deflating minus while inflating
        dp = np.gradient(p)[ok]
        res = f[ok] - A @ cf
        down, up = dp < -0.5, dp > 0.5
        if down.sum() > 10 and up.sum() > 10:
            hyst.append(float(np.mean(res[down]) - np.mean(res[up])))
    mean = lambda xs: float(np.mean(xs)) if xs else None  # noqa: E731
    return ContactMeasures(mean(f_drift), mean(v_drift), mean(hyst), n)


def identify(rec) -> list[Estimate]:
    tip = [e for e in rec.of("tip") if e.force is not None]
    if not tip:
        why = "no tip-contact episode with force"
        return [
            Estimate(k, None, False, why, written=False)
            for k in ("contact.force_drift_per_min", "contact.flex_drift_v_per_min", "contact.hysteresis_n")
        ]
    m = measure([(e.pressure, e.flex, e.force) for e in tip], rec.fps)
    basis = f"tip force and flex vs pressure, pressure² and time, {len(tip)} episode(s), {m.samples} contact samples"
    return [
        Estimate(
            "contact.force_drift_per_min",
            m.force_drift_per_min,
            m.force_drift_per_min is not None,
            basis + ": relative change of the force at equal pressure per minute",
            written=False,
        ),
        Estimate(
            "contact.flex_drift_v_per_min",
            m.flex_drift_v_per_min,
            m.flex_drift_v_per_min is not None,
            basis + ": change of the flex reading at equal pressure, V/min",
            written=False,
        ),
        Estimate(
            "contact.hysteresis_n",
            m.hysteresis_n,
            m.hysteresis_n is not None,
            "tip force while deflating minus while inflating at equal pressure (residual of that fit)",
            written=False,
        ),
    ]
