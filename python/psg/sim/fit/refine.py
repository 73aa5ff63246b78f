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
from .estimate import Estimate
from .recording import Recording
from .regulator import RegulatorModel

MAX_SAMPLES = 6000  # of the recording used per evaluation (enough for these two parameters)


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
                [s[:, cols] for s in reemulate(rec, cfg, robot, regulators, episodes=eps, targets=False)]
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
            sim = reemulate(rec, cfg, robot, regulators, episodes=eps)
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
            sim = reemulate(rec, cfg, robot, regulators, episodes=eps, targets=False)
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
