"""The pressure-to-bending map and the flex sensor's curve, from free-bending episodes.

Bending angle from the markers: free, the finger bends at constant curvature, so the heading
along it grows linearly with arc length: the markers lie on a circle of radius L/θ. A circle
fit per sample gives θ (markers assumed evenly spaced to the tip, as the emulator's). In the plant, the free finger settles at
θ + aθ³ = gain·P_eff, with P_eff = (1-c)·P + c·(P low-passed over τ_c) (its creep, the
rate-dependent hysteresis): gain, a, c and τ_c by least squares on quasi-steady samples.
The flex divider reads V = Vs·R_d/(R_d + R_flat·(1 + kθ)), so 1/V is linear in θ: R_flat and
k by linear regression. Without markers the angle comes from the default bending map (said so).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import lfilter

from .estimate import Estimate, noise_std, r_squared, rel_se_from_jacobian
from .recording import Recording


def marker_angle(markers: np.ndarray) -> np.ndarray:
    """(T, M, A) markers of one finger -> (T,) bending angle, rad (NaN where a marker is missing)."""
    x = np.asarray(markers, float)
    if x.shape[2] > 2:  # 3D: the bending plane is the markers' two leading principal axes
        flat = x.reshape(-1, x.shape[2])
        flat = flat[np.all(np.isfinite(flat), axis=1)]
        mean = flat.mean(axis=0)
        _, _, vt = np.linalg.svd(flat - mean, full_matrices=False)
        x = (x - mean) @ vt[:2].T
    # constant curvature: the markers lie on a circle of radius L/θ; an algebraic (Kåsa) circle
    # fit per row, x² + y² + D·x + E·y + F = 0, weighs every marker alike (a chord from one
    # marker would carry that marker's noise into the angle)
    pts = x[..., :2] - np.nanmean(x[..., :2], axis=1, keepdims=True)
    A = np.concatenate([pts, np.ones(pts.shape[:2] + (1,))], axis=2)  # (T, M, 3)
    b = -np.sum(pts**2, axis=2)  # (T, M)
    ok = np.all(np.isfinite(A), axis=(1, 2))
    theta = np.full(len(x), np.nan)
    ata = np.einsum("tmi,tmj->tij", A[ok], A[ok])
    atb = np.einsum("tmi,tm->ti", A[ok], b[ok])
    d, e, f = np.linalg.solve(ata + 1e-12 * np.eye(3), atb[..., None])[..., 0].T
    r2 = np.clip(0.25 * (d**2 + e**2) - f, 1e-12, None)
    length = np.sum(np.hypot(*np.diff(pts[ok], axis=1).transpose(2, 0, 1)), axis=1)  # polyline, marker 1 to M
    m = x.shape[1]
    theta[ok] = (length * m / (m - 1)) / np.sqrt(r2)  # arc from the base: L = polyline·M/(M-1)
    return theta


def static_angle(drive: np.ndarray, a: float) -> np.ndarray:
    """θ with θ + aθ³ = drive (Newton from the linear guess; K is monotonic)."""
    th = np.array(drive, float)
    for _ in range(30):
        th = th - (th + a * th**3 - drive) / (1 + 3 * a * th**2)
    return th


def creep_pressure(p: np.ndarray, c: float, tau_s: float, dt: float) -> np.ndarray:
    """The finger's effective pressure: (1-c)·P + c·(P low-passed over tau_s)."""
    p = np.nan_to_num(p, nan=float(np.nanmean(p)))
    k = 1 - np.exp(-dt / tau_s)
    slow = lfilter([k], [1, -(1 - k)], p, zi=[(1 - k) * p[0]])[0]
    return (1 - c) * p + c * slow


def _quasi_steady(p: np.ndarray, noise: float) -> np.ndarray:
    """Samples whose pressure barely moves around them (the finger's own 3 Hz dynamics settled)."""
    d = np.abs(np.diff(p, prepend=p[0]))
    d2 = np.abs(np.diff(p, append=p[-1]))
    return (d < 4 * noise + 1e-9) & (d2 < 4 * noise + 1e-9)


def dahl_state(p_smooth: np.ndarray, gain: float, switch_rad: float) -> np.ndarray:
    """The silicone friction's state z (-1..1) along a noise-free pressure: it follows the
    direction of the bend, reversing within ``switch_rad`` of it (each half bends gain·ΔP/2)."""
    z = np.zeros(len(p_smooth))
    dphi = np.diff(np.nan_to_num(p_smooth), prepend=0.0) * 0.5 * gain
    zk = 0.0
    for k, d in enumerate(dphi):
        if d != 0.0:
            s = 1.0 if d > 0 else -1.0
            zk = s + (zk - s) * np.exp(-abs(d) / switch_rad)
        z[k] = zk
    return z


def smooth_pressure(e, c: int, regulator) -> np.ndarray:
    """A noise-free pressure: the fitted regulator's response to the recorded duties, else a
    5-sample moving average of the recording (for the friction's direction only)."""
    from scipy.ndimage import uniform_filter1d

    if e.duty is not None and regulator is not None:
        from .regulator import _commands

        u = _commands(e.duty[:, c], regulator.set_kpa_per_duty, 0.0)
        return regulator.gain * regulator.response(u) + regulator.offset_kpa
    return uniform_filter1d(np.nan_to_num(e.pressure[:, c], nan=0.0), 5)


def identify(rec: Recording, defaults: dict, regulators: list | None = None) -> tuple[list[Estimate], dict]:
    """Finger map and flex curve estimates, and the per-episode angles used (for figures)."""
    fin, flex, board = defaults["finger"], defaults["flex"], defaults["board"]
    hyst = defaults.get("hysteresis")  # the plant's bending friction, where it has one
    dt = 1.0 / rec.fps
    free = rec.of("free")
    out: list[Estimate] = []
    info: dict = {}
    if not free:
        why = "no free-bending episode: the bending map and the flex curve are confounded with contact"
        for k in ("finger.gain_rad_per_kpa", "finger.stiffening", "flex.r_flat_kohm", "flex.k_per_rad"):
            out.append(Estimate(k, fin.get(k.split(".")[1], flex.get(k.split(".")[1])), False, why))
        return out, info
    noise = float(np.nanmedian([noise_std(e.pressure[:, c]) for e in free for c in range(rec.n_channels)]))
    gains, stiff, creep, creep_tau, friction, r_flat, k_rad = [], [], [], [], [], [], []
    q_bend, q_flex = [], []
    for c in range(rec.n_channels):
        ps = [e.pressure[:, c] for e in free]
        if rec.has_markers:
            th = [marker_angle(e.markers[:, c]) for e in free]

            x0 = [fin["gain_rad_per_kpa"], fin["stiffening"], fin["creep_fraction"], fin["creep_tau_s"]]
            lo, hi = [1e-5, 0.0, 0.0, 0.05], [1.0, 5.0, 0.9, 60.0]
            zs = [np.zeros(len(p)) for p in ps]
            if hyst is not None:  # θ + aθ³ = gain·P_eff·(1 - h·z): the friction holds the bend back
                reg = regulators[c] if regulators else None
                zs = [dahl_state(smooth_pressure(e, c, reg), x0[0], hyst["switch_rad"]) for e in free]
                x0, lo, hi = x0 + [max(hyst["friction_fraction"], 0.01)], lo + [0.0], hi + [0.5]

            def resid(x: np.ndarray, ps: list = ps, th: list = th, zs: list = zs) -> np.ndarray:
                r = []
                h = x[4] if len(x) > 4 else 0.0
                for p, t, z in zip(ps, th, zs):
                    pe = creep_pressure(p, x[2], x[3], dt)
                    ok = _quasi_steady(p, noise) & np.isfinite(t) & np.isfinite(p)
                    r.append(static_angle(x[0] * pe[ok] * (1 - h * z[ok]), x[1]) - t[ok])
                return np.concatenate(r)

            fit = least_squares(resid, x0=x0, bounds=(lo, hi), x_scale="jac")
            gains.append(fit.x[0])
            stiff.append(fit.x[1])
            creep.append(fit.x[2])
            creep_tau.append(fit.x[3])
            if hyst is not None:
                friction.append(fit.x[4])
            t_all = np.concatenate(
                [t[_quasi_steady(p, noise) & np.isfinite(t) & np.isfinite(p)] for p, t in zip(ps, th)]
            )
            q_bend.append(
                {
                    "rel_se": rel_se_from_jacobian(fit.jac, fit.fun, fit.x),
                    "r2": r_squared(t_all, t_all + fit.fun),
                    "n": len(t_all),
                }
            )
            x = fit.x
        else:
            x = [fin["gain_rad_per_kpa"], fin["stiffening"], fin["creep_fraction"], fin["creep_tau_s"]]
            th = [static_angle(x[0] * creep_pressure(p, x[2], x[3], dt), x[1]) for p in ps]
        # flex: 1/V = (R_d + R_flat)/(Vs·R_d) + R_flat·k/(Vs·R_d)·θ over every free sample
        v = np.concatenate([e.flex[:, c] for e in free])
        t = np.concatenate(th)
        ok = np.isfinite(v) & np.isfinite(t) & (v > 0)
        A = np.column_stack([np.ones(ok.sum()), t[ok]])
        (icpt, slope), *_ = np.linalg.lstsq(A, 1.0 / v[ok], rcond=None)
        vs, rd = board["supply_v"], flex["r_divider_kohm"]
        rf = rd * (icpt * vs - 1.0)
        r_flat.append(rf)
        k_rad.append(slope * vs * rd / rf)
        q_flex.append({"r2": r_squared(1.0 / v[ok], A @ np.array([icpt, slope])), "n": int(ok.sum())})
    info["angles"] = th
    n_free = sum(len(e.pressure) for e in free)
    if rec.has_markers:
        se = np.max([q["rel_se"] for q in q_bend], axis=0)
        r2 = min(q["r2"] for q in q_bend)
        basis = (
            f"marker bending angle vs pressure, {len(free)} free episode(s), "
            f"{sum(q['n'] for q in q_bend)} quasi-steady samples; R² ≥ {r2:.4f}"
        )
        for key, vals, s in (
            ("finger.gain_rad_per_kpa", gains, se[0]),
            ("finger.stiffening", stiff, se[1]),
            ("finger.creep_fraction", creep, se[2]),
            ("finger.creep_tau_s", creep_tau, se[3]),
            *((("hysteresis.friction_fraction", friction, se[4]),) if friction else ()),
        ):
            # the creep's share and time constant trade off against the finger's own (3 Hz) lag
            # at 10 Hz sampling: in the recovery check they came out 20-50 % off with small
            # standard errors, so they are reported but the defaults are kept
            ok = bool(s < 0.1) and "creep" not in key
            default = defaults[key.split(".")[0]][key.split(".")[1]]
            out.append(
                Estimate(
                    key,
                    float(np.mean(vals)) if ok else default,
                    ok,
                    basis
                    if ok
                    else f"{basis}; estimate {np.mean(vals):.4g} "
                    + ("confounded with the finger's dynamics" if "creep" in key else "too uncertain")
                    + ": default kept",
                    f"rel. s.e. {s:.1%}",
                    float(s),
                )
            )
        spread = float(np.std(gains) / np.mean(gains)) if rec.n_channels > 1 else 0.0
        out.append(
            Estimate(
                "finger.spread",
                spread,
                True,
                "spread of the fingers' gains" if rec.n_channels > 1 else "one finger: its own values are written",
            )
        )
    else:
        why = "no markers: the bending angle is not observed (flex alone confounds gain and sensor slope)"
        for key in ("finger.gain_rad_per_kpa", "finger.stiffening", "finger.creep_fraction", "finger.creep_tau_s"):
            out.append(Estimate(key, fin[key.split(".")[1]], False, why))
    src = "marker angle" if rec.has_markers else "the default bending map's angle (no markers)"
    r2f = min(q["r2"] for q in q_flex)
    fb = f"1/flex vs {src}, {n_free} free samples; R² ≥ {r2f:.4f}"
    out.append(
        Estimate(
            "flex.r_flat_kohm", float(np.mean(r_flat)), True, fb, f"per unit {', '.join(f'{r:.3f}' for r in r_flat)} kΩ"
        )
    )
    out.append(
        Estimate("flex.k_per_rad", float(np.mean(k_rad)), True, fb, f"per unit {', '.join(f'{k:.3f}' for k in k_rad)}")
    )
    out.append(
        Estimate(
            "flex.unit_spread",
            float(np.sqrt(3) * np.std(r_flat) / np.mean(r_flat)) if rec.n_channels > 1 else 0.0,
            True,
            "spread of the units' flat resistance" if rec.n_channels > 1 else "one unit: its resistance is written",
        )
    )
    # flex read noise: Δ² MAD over free samples, less the ADC's quantisation and conversion noise
    fn = float(np.nanmedian([noise_std(e.flex[:, c]) for e in free for c in range(rec.n_channels)]))
    lsb = board["adc_vref_mv"] / 2 ** board["adc_bits"]
    sensor_mv = np.sqrt(max((fn * 1e3) ** 2 - lsb**2 / 12 - (board["adc_noise_lsb"] * lsb) ** 2, 0.0))
    out.append(
        Estimate(
            "flex.noise_mv",
            float(sensor_mv),
            True,
            f"flex Δ² MAD over free samples: {fn * 1e3:.2f} mV, less the ADC's share",
        )
    )
    return out, info
