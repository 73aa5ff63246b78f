"""Estimates that need the whole plant: run the emulator on the recording's commands and
match it (output error). The regulator's time constant (its deadband and play bias the
linear fit) and the finger's bending stiffness (it sets the force a blocked tip pushes with)."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any, Callable

import numpy as np
from scipy.optimize import minimize_scalar

from .config import defaults
from .contact import force_magnitude
from .emulate import reemulate
from .estimate import Estimate, rel_se_from_jacobian
from .recording import Recording
from .regulator import RegulatorModel

MAX_SAMPLES = 6000  # of the recording used per evaluation (enough for these parameters)
# the emulator's noise seed while fitting: not a recording's own (psg-collect seeds episodes 0, 1, ...),
# so an emulated recording is not matched noise draw for noise draw
SEED = 10_000


def _subset(rec: Recording, which: Callable[[Any], bool]) -> list[int]:
    out, n = [], 0
    for k, e in enumerate(rec.episodes):
        if which(e) and n < MAX_SAMPLES:
            out.append(k)
            n += len(e.pressure)
    return out


def _config(render: Callable[[dict], str], values: dict, tmp: Path) -> Path:
    path = tmp / "candidate.toml"
    path.write_text(render(values))
    return path


def regulator_tau(
    rec: Recording, robot: str, values: dict, render: Callable[[dict], str], regulators: list[RegulatorModel]
) -> Estimate | None:
    if not rec.has_duty:
        return None
    eps = _subset(rec, lambda e: True)
    cols = [rec.feature_names.index(n) for n in rec.pressure_names]
    rec_p = np.concatenate([rec.episodes[k].pressure for k in eps])
    tau0 = float(values["regulator.tau_s"])
    with tempfile.TemporaryDirectory() as tmp:

        def sse(tau: float) -> float:
            cfg = _config(render, {**values, "regulator.tau_s": tau}, Path(tmp))
            sim = np.concatenate(
                [s[:, cols] for s in reemulate(rec, cfg, robot, regulators, seed=SEED, episodes=eps, targets=False)]
            )
            ok = np.isfinite(sim) & np.isfinite(rec_p)
            return float(np.mean((sim[ok] - rec_p[ok]) ** 2))

        r = minimize_scalar(sse, bounds=(0.5 * tau0, 1.5 * tau0), method="bounded", options={"xatol": 0.002 * tau0})
    rms = float(np.sqrt(r.fun))
    return Estimate(
        "regulator.tau_s",
        float(r.x),
        True,
        f"emulated vs recorded pressure under the recorded duties ({sum(len(rec.episodes[k].pressure) for k in eps)} "
        f"samples; the linear fit's {tau0:.4f} s refined)",
        f"pressure rms error {rms:.3f} kPa",
    )


def bending_stiffness(
    rec: Recording, robot: str, values: dict, render: Callable[[dict], str], regulators: list[RegulatorModel]
) -> Estimate | None:
    eps = _subset(rec, lambda e: e.behaviour == "tip" and e.force is not None)
    if not eps:
        return None
    k = float(values["finger.bending_stiffness_nmm_per_rad"])
    rec_f = np.concatenate([force_magnitude(rec.episodes[j].force) for j in eps])
    fcols = [rec.feature_names.index(n) for n in rec.force_names]
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(3):  # the blocked force is nearly proportional to the stiffness: a fixed point
            cfg = _config(render, {**values, "finger.bending_stiffness_nmm_per_rad": k}, Path(tmp))
            sim = reemulate(rec, cfg, robot, regulators, seed=SEED, episodes=eps)
            sim_f = np.concatenate([force_magnitude(s[:, fcols]) for s in sim])
            ok = np.isfinite(sim_f) & np.isfinite(rec_f)
            ratio = float(np.mean(rec_f[ok]) / max(np.mean(sim_f[ok]), 1e-9))
            k *= ratio
            if abs(ratio - 1) < 0.005:
                break
    nrmse = float(np.sqrt(np.mean((sim_f[ok] * ratio - rec_f[ok]) ** 2)) / max(np.ptp(rec_f[ok]), 1e-9))
    return Estimate(
        "finger.bending_stiffness_nmm_per_rad",
        k,
        True,
        f"mean emulated vs recorded tip force, {len(eps)} tip episode(s), {int(ok.sum())} samples",
        f"force NRMSE {nrmse:.1%} (range-normalised)",
    )


def regulator_gain_offset(
    rec: Recording, robot: str, values: dict, render: Callable[[dict], str], regulators: list[RegulatorModel]
) -> list[Estimate]:
    """The unit's gain through the emulator's own measurement chain: the affine map (gain,
    offset) fitted to the recording is compared with the same map fitted to the emulated
    pressure, and the command scale (``board.pwm_high_mv``) is moved until the gains agree (the
    chain has its own slope and offset from the regulator's deadband and play and the bridge's
    calibration, so the linear fit's gain alone is biased). The offset is only reported: the
    recorded pressure reads the same at rest whatever the sensor's transfer offset (in the
    recovery check a 1.5 kPa change of it did not show), so it is not identifiable."""
    from .regulator import fit_channel

    if not rec.has_duty:
        return []
    eps = _subset(rec, lambda e: True)
    cols = [rec.feature_names.index(n) for n in rec.pressure_names]
    per_duty = regulators[0].set_kpa_per_duty
    dt = 1.0 / rec.fps
    g_rec = float(np.mean([m.gain for m in regulators]))
    c_rec = float(np.mean([m.offset_kpa for m in regulators]))
    d = defaults()
    pwm, off = float(d["board"]["pwm_high_mv"]), float(d["pressure_sensor"]["offset"])
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(3):
            cfg = _config(
                render, {**values, "board.pwm_high_mv": int(round(pwm)), "pressure_sensor.offset": off}, Path(tmp)
            )
            sim = reemulate(rec, cfg, robot, regulators, seed=SEED, episodes=eps, targets=False)
            fits = [
                fit_channel([(rec.episodes[k].duty[:, c], s[:, cols[c]]) for k, s in zip(eps, sim)], dt, per_duty, 0.0)[
                    0
                ]
                for c in range(rec.n_channels)
            ]
            g_sim = float(np.mean([m.gain for m in fits]))
            c_sim = float(np.mean([m.offset_kpa for m in fits]))
            pwm *= g_rec / g_sim
            if abs(g_rec / g_sim - 1) < 1e-3:
                break
    basis = (
        f"recorded vs emulated duty -> pressure map: gain {g_rec:.4f} vs {g_sim:.4f}, "
        f"offset {c_rec:+.2f} vs {c_sim:+.2f} kPa ({sum(len(rec.episodes[k].pressure) for k in eps)} samples)"
    )
    return [
        Estimate("board.pwm_high_mv", int(round(pwm)), True, basis, f"gain matched to {abs(g_rec / g_sim - 1):.2%}"),
    ]


# the plant's contact-wear and hysteresis keys, each matched to the contact measure it drives most
WEAR_KEYS = (
    ("wear.slip_max_mm", "force_drift_per_min"),  # the slide past the bulb: the force falls at equal pressure
    ("wear.flex_drift_max", "flex_drift_v_per_min"),  # the sensor's baseline drift in contact
    ("hysteresis.friction_fraction", "hysteresis_n"),  # deflating - inflating force at equal pressure
)


def contact_wear(
    rec: Recording, robot: str, values: dict, render: Callable[[dict], str], regulators: list[RegulatorModel]
) -> list[Estimate]:
    """Simulated method of moments: the wear and hysteresis keys move (scipy least squares, in
    multiples of their defaults) until the re-emulated tip episodes show the recording's force
    drift, flex drift and hysteresis. Their time constants and the pad's softening keep their
    defaults: within one recording only the early rate of each saturating effect shows, and the
    softening's force fall is confounded with the slide's."""
    from scipy.optimize import least_squares

    from .contact import measure

    d = defaults()
    # a key already identified more directly (the friction, from free bending) is not moved here
    keys = [(k, m) for k, m in WEAR_KEYS if k.split(".")[0] in d and k not in values]
    eps = _subset(rec, lambda e: e.behaviour == "tip" and e.force is not None)
    if not keys or not eps:
        return []
    target = measure([(rec.episodes[j].pressure, rec.episodes[j].flex, rec.episodes[j].force) for j in eps], rec.fps)
    keys = [(k, m) for k, m in keys if getattr(target, m) is not None]
    if not keys:
        return []
    base = np.array([float(d[k.split(".")[0]][k.split(".")[1]]) for k, _ in keys])
    goal = np.array([getattr(target, m) for _, m in keys])
    floor = {"force_drift_per_min": 1e-3, "flex_drift_v_per_min": 1e-4, "hysteresis_n": 0.05}  # the measures' noise
    scale = np.maximum(np.abs(goal), [floor[m] for _, m in keys])
    cols = (
        [rec.feature_names.index(n) for n in rec.pressure_names],
        [rec.feature_names.index(n) for n in rec.flex_names],
        [rec.feature_names.index(n) for n in rec.force_names],
    )
    seen: dict[tuple, np.ndarray] = {}
    with tempfile.TemporaryDirectory() as tmp:

        def moments(x: np.ndarray) -> np.ndarray:
            key = tuple(np.round(x, 6))
            if key not in seen:
                v = {**values, **{k: float(b * xi) for (k, _), b, xi in zip(keys, base, x)}}
                sim = reemulate(rec, _config(render, v, Path(tmp)), robot, regulators, seed=SEED, episodes=eps)
                got = measure([(s[:, cols[0]], s[:, cols[1]], s[:, cols[2]]) for s in sim], rec.fps)
                seen[key] = np.array([np.nan_to_num(getattr(got, m) or 0.0) for _, m in keys])
            return seen[key]

        fit = least_squares(
            lambda x: (moments(x) - goal) / scale,
            x0=np.ones(len(keys)),
            bounds=(0.0, 10.0),
            diff_step=0.25,
            max_nfev=10,
        )
        final = moments(fit.x)
        # identifiable only if the moments stand out of their noise: the fitted plant run again
        # with other noise must show the same moments within 10 %
        v = {**values, **{k: float(b * xi) for (k, _), b, xi in zip(keys, base, fit.x)}}
        sim = reemulate(rec, _config(render, v, Path(tmp)), robot, regulators, seed=SEED + 1, episodes=eps)
        again = measure([(s[:, cols[0]], s[:, cols[1]], s[:, cols[2]]) for s in sim], rec.fps)
        noise = np.array([abs(np.nan_to_num(getattr(again, m) or 0.0) - f) for (_, m), f in zip(keys, final)])
    # the flex drift's moment also moves with the slide (a less constrained finger bends more):
    # without the slide identified it is not either
    slide_ok = True
    for i, (k, _m) in enumerate(keys):
        if k == "wear.slip_max_mm":
            slide_ok = bool(noise[i] / max(abs(goal[i]), 1e-12) < 0.1)
    out = []
    minutes = sum(len(rec.episodes[j].pressure) for j in eps) / rec.fps / 60
    for i, (k, m) in enumerate(keys):
        rel = float(noise[i] / max(abs(goal[i]), 1e-12))
        ok = rel < 0.1 and (slide_ok or k == "hysteresis.friction_fraction")
        out.append(
            Estimate(
                k,
                float(base[i] * fit.x[i]) if ok else float(base[i]),
                ok,
                f"re-emulated vs recorded tip {m.replace('_', ' ')}: {final[i]:.4g} vs {goal[i]:.4g} "
                f"({len(eps)} tip episode(s), {minutes:.1f} min; {len(seen) + 1} emulator runs)"
                + (
                    ""
                    if ok
                    else f"; estimate {base[i] * fit.x[i]:.4g} not identifiable: the moment moves {rel:.0%} with the "
                    "noise alone"
                    + ("" if rel >= 0.1 else " or the slide is not identified")
                    + " (a longer tip recording is needed), default kept"
                ),
                f"moment's noise {rel:.0%} of it",
                rel,
            )
        )
    return out


def bending_map(
    rec: Recording, robot: str, values: dict, render: Callable[[dict], str], regulators: list[RegulatorModel]
) -> list[Estimate]:
    """The free finger's gain, stiffening, flex curve and (where the plant has it) the silicone's
    friction, by output error: the emulator bends under the recorded commands and its markers'
    bending angle and its flex reading are matched to the recording's (scipy least squares from the static fit's values). The
    friction's stick band and the finger's own overshoot bias the static fit (11 % in gain at a
    3 % friction in the recovery check); the emulator has neither problem."""
    from scipy.optimize import least_squares

    from .bending import marker_angle

    if not rec.has_markers:
        return []
    d = defaults()
    keys = ["finger.gain_rad_per_kpa", "finger.stiffening", "flex.r_flat_kohm", "flex.k_per_rad"]
    if "hysteresis" in d:
        keys.append("hysteresis.friction_fraction")
    start = np.array([float(values.get(k, d[k.split(".")[0]][k.split(".")[1]])) for k in keys])
    start = np.where(start > 0, start, [0.01, 0.1, 11.0, 3.7, 0.02][: len(keys)])
    eps = _subset(rec, lambda e: e.behaviour == "free" and e.markers is not None)
    if not eps:
        return []
    idx = {n: i for i, n in enumerate(rec.feature_names)}
    cols = [[[idx[a] for a in marker] for marker in finger] for finger in rec.marker_names]  # [finger][marker][axis]
    flex_cols = [idx[n] for n in rec.flex_names]
    want = [np.stack([marker_angle(rec.episodes[j].markers[:, c]) for j in eps]) for c in range(rec.n_channels)]
    want = np.concatenate([w.ravel() for w in want])
    want_flex = np.concatenate([rec.episodes[j].flex.ravel() for j in eps])
    # residuals in units of their noise: the angle's (~0.02 rad at 0.1 mm mocap noise) and the flex's
    flex_scale = max(float(values.get("flex.noise_mv", 3.0)) * 1e-3, 1e-3)
    with tempfile.TemporaryDirectory() as tmp:

        def resid(x: np.ndarray) -> np.ndarray:
            v = {**values, **{k: float(s * xi) for k, s, xi in zip(keys, start, x)}}
            sim = reemulate(
                rec, _config(render, v, Path(tmp)), robot, regulators, seed=SEED, episodes=eps, targets=True
            )
            got = []
            for c in range(rec.n_channels):
                got.append(np.stack([marker_angle(np.stack([s[:, m] for m in cols[c]], axis=1)) for s in sim]).ravel())
            r = (np.concatenate(got) - want) / 0.02
            rf = (np.concatenate([s[:, flex_cols].ravel() for s in sim]) - want_flex) / flex_scale
            r = np.concatenate([r, rf])
            return np.where(np.isfinite(r), r, 0.0)

        fit = least_squares(
            resid,
            x0=np.ones(len(keys)),
            bounds=([0.5, 0.0, 0.3, 0.3, 0.0][: len(keys)], [2.0, 5.0, 3.0, 3.0, 10.0][: len(keys)]),
            diff_step=0.02,
            max_nfev=15,
        )
    n_angle = len(want)
    rms = float(np.sqrt(np.mean(fit.fun[:n_angle] ** 2))) * 0.02
    rms_flex = float(np.sqrt(np.mean(fit.fun[n_angle:] ** 2))) * flex_scale
    se = rel_se_from_jacobian(fit.jac, fit.fun, fit.x)
    n = int(np.isfinite(want).sum())
    return [
        Estimate(
            k,
            float(s * xi),
            bool(e < 0.1),
            f"emulated vs recorded marker bending angle and flex, free episodes, {n} samples "
            "(output error from the static fit)" + ("" if e < 0.1 else ": too uncertain, default kept"),
            f"angle rms {rms:.4f} rad, flex rms {rms_flex * 1e3:.2f} mV; rel. s.e. {e:.1%}",
            float(e),
        )
        for k, s, xi, e in zip(keys, start, fit.x, se)
    ]
