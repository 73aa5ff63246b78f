"""The regulator (duty -> chamber pressure): first order plus dead time, with the unit's gain
and the pressure sensor's offset, identified from the recorded duties.

At sample period ``dt`` the command in effect over ``[t_k, t_k+1)`` is ``u_k`` (psg-collect
records it in row ``k+1``: the board reports the duty the sample was taken under). With a dead
time ``d = n·dt + f`` (``0 <= f < dt``) the chamber sees ``u_{k-n-1}`` until ``t_k + f`` and
``u_{k-n}`` after, so the exact sampled first-order response is

    p_{k+1} = a·p_k + (1 - a2)·u_{k-n} + (a2 - a)·u_{k-n-1},   a = e^{-dt/τ}, a2 = e^{-(dt-f)/τ}

and the recording reads ``g·p + c`` (``g``: the unit's gain, ``c``: the sensor's offset at rest).
``g`` and ``c`` are linear and solved exactly for each (τ, d); τ and d by least squares.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import lfilter

from .estimate import Estimate, noise_std, r_squared, rel_se_from_jacobian
from .recording import Recording


@dataclass
class RegulatorModel:
    """The sampled regulator of one channel (see the module doc)."""

    tau_s: float  # time constant
    dead_time_s: float  # transport delay
    gain: float  # unit gain g (1 = nominal)
    offset_kpa: float  # sensor offset c at rest
    set_kpa_per_duty: float  # nominal set point per unit duty (250 kPa with the shipped board)
    dt: float  # sample period, s

    def coefficients(self) -> tuple[int, float, float, float]:
        n, f = divmod(self.dead_time_s, self.dt)
        a = np.exp(-self.dt / self.tau_s)
        a2 = np.exp(-(self.dt - f) / self.tau_s)
        return int(n), float(a), float(1 - a2), float(a2 - a)

    def response(self, u: np.ndarray) -> np.ndarray:
        """Model pressure p_k (set-point units, before g and c) for commands u_k over [t_k, t_k+1)."""
        n, a, b0, b1 = self.coefficients()
        us = np.concatenate([np.zeros(n), u])[: len(u)]
        # p_{k+1} = a p_k + b0 us_k + b1 us_{k-1}, p_0 = 0 (the episode starts vented)
        y = lfilter([b0, b1], [1.0, -a], us)
        return np.concatenate([[0.0], y[:-1]])

    def commands_for(self, pressure: np.ndarray) -> np.ndarray:
        """Duties (0..1, one per tick, each in effect until the next) under which this regulator
        follows a recorded pressure: the model inverted (a data set without recorded duties)."""
        n, a, b0, b1 = self.coefficients()
        p = (np.nan_to_num(np.asarray(pressure, float), nan=0.0) - self.offset_kpa) / self.gain
        target = np.concatenate([p[n + 1 :], np.repeat(p[-1], n + 1)])  # p_{k+n+1}
        now = np.concatenate([p[n:], np.repeat(p[-1], n)])  # p_{k+n}
        u = np.zeros(len(p))
        prev = 0.0
        for k in range(len(p)):
            u[k] = (target[k] - a * now[k] - b1 * prev) / b0
            u[k] = min(max(u[k], 0.0), self.set_kpa_per_duty)  # what a duty 0..1 can ask
            prev = u[k]
        return u / self.set_kpa_per_duty


def set_kpa_per_duty(defaults: dict) -> float:
    b, r = defaults["board"], defaults["regulator"]
    return r["full_scale_kpa"] * (b["pwm_high_mv"] / 1000.0) / r["input_full_scale_v"]


def _commands(duty_rows: np.ndarray, per_duty: float, min_kpa: float) -> np.ndarray:
    """u_k from the recorded duty column (row k+1 holds the command in effect over [t_k, t_k+1))."""
    d = np.nan_to_num(np.asarray(duty_rows, float), nan=0.0)
    u = np.concatenate([d[1:], d[-1:]]) * per_duty
    return np.where(u < min_kpa, 0.0, u)


def fit_channel(
    episodes: list[tuple[np.ndarray, np.ndarray]], dt: float, per_duty: float, min_kpa: float
) -> tuple[RegulatorModel, dict]:
    """Fit one channel from (duty rows, pressure rows) per episode."""
    us = [_commands(d, per_duty, min_kpa) for d, _ in episodes]
    ps = [np.asarray(p, float) for _, p in episodes]

    def model_of(x: np.ndarray, g: float = 1.0, c: float = 0.0) -> RegulatorModel:
        return RegulatorModel(float(x[0]), float(x[1]), g, c, per_duty, dt)

    def basis(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m = model_of(x)
        y = np.concatenate([m.response(u) for u in us])
        p = np.concatenate(ps)
        ok = np.isfinite(p)
        return y[ok], p[ok]

    def resid(x: np.ndarray) -> np.ndarray:
        y, p = basis(x)
        A = np.column_stack([y, np.ones_like(y)])
        coef, *_ = np.linalg.lstsq(A, p, rcond=None)
        return A @ coef - p

    best = None
    for d0 in (0.2 * dt, 0.5 * dt, 1.2 * dt):
        r = least_squares(resid, x0=[0.2, d0], bounds=([0.005, 0.0], [5.0, 5 * dt]), diff_step=1e-3)
        if best is None or r.cost < best.cost:
            best = r
    y, p = basis(best.x)
    A = np.column_stack([y, np.ones_like(y)])
    (g, c), *_ = np.linalg.lstsq(A, p, rcond=None)
    res = A @ np.array([g, c]) - p
    rse = rel_se_from_jacobian(best.jac, best.fun, best.x)
    model = model_of(best.x, float(g), float(c))
    return model, {
        "r2": r_squared(p, A @ np.array([g, c])),
        "rel_se": rse,
        "noise_kpa": noise_std(res),
        "n": int(len(p)),
    }


def _pressure_noise(noise_kpa: float, defaults: dict, source: str) -> Estimate:
    """``pressure_sensor.noise_fs`` from a pressure noise in kPa, less the ADC's share."""
    board, ps = defaults["board"], defaults["pressure_sensor"]
    adc_v = board["adc_vref_mv"] * 1e-3 / 2 ** board["adc_bits"]
    adc_kpa_var = (adc_v**2 / 12 + (board["adc_noise_lsb"] * adc_v) ** 2) / (board["supply_v"] * ps["sensitivity"]) ** 2
    sensor_kpa = np.sqrt(max(noise_kpa**2 - adc_kpa_var, 0.0))
    return Estimate(
        "pressure_sensor.noise_fs",
        float(sensor_kpa * board["supply_v"] * ps["sensitivity"] / ps["full_span_v"]),
        True,
        f"{source}: {noise_kpa:.3f} kPa rms (Δ² MAD), less the ADC's share",
    )


def identify(rec: Recording, defaults: dict) -> tuple[list[Estimate], list[RegulatorModel]]:
    """Regulator and pressure-sensor estimates; with no recorded duties, the defaults (said so)."""
    reg, ps, board = defaults["regulator"], defaults["pressure_sensor"], defaults["board"]
    per_duty = set_kpa_per_duty(defaults)
    dt = 1.0 / rec.fps
    nominal = [RegulatorModel(reg["tau_s"], reg["dead_time_s"], 1.0, 0.0, per_duty, dt) for _ in range(rec.n_channels)]
    if not rec.has_duty:
        why = "no recorded duties (duty_N columns): the command-to-pressure path is not observed"
        keys = ["regulator.tau_s", "regulator.dead_time_s", "board.pwm_high_mv", "pressure_sensor.offset"]
        cur = [reg["tau_s"], reg["dead_time_s"], board["pwm_high_mv"], ps["offset"]]
        out = [Estimate(k, v, False, why) for k, v in zip(keys, cur)]
        # the noise still shows: Δ² MAD of the pressure itself (robust to its steps and ramps)
        noise = float(np.nanmedian([noise_std(e.pressure[:, c]) for e in rec.episodes for c in range(rec.n_channels)]))
        return out + [_pressure_noise(noise, defaults, "the recorded pressure")], nominal
    models, stats = [], []
    for c in range(rec.n_channels):
        m, s = fit_channel([(e.duty[:, c], e.pressure[:, c]) for e in rec.episodes], dt, per_duty, reg["min_kpa"])
        models.append(m)
        stats.append(s)
    n = sum(s["n"] for s in stats)
    r2 = min(s["r2"] for s in stats)
    basis = f"duty -> pressure, {rec.n_channels} channel(s), {n} samples; R² ≥ {r2:.4f}"
    tau = float(np.mean([m.tau_s for m in models]))
    dead = float(np.mean([m.dead_time_s for m in models]))
    gains = np.array([m.gain for m in models])
    offsets = np.array([m.offset_kpa for m in models])
    se_tau = float(max(s["rel_se"][0] for s in stats))
    se_dead = float(max(s["rel_se"][1] for s in stats))
    out = [
        Estimate("regulator.tau_s", tau, True, basis, f"rel. s.e. {se_tau:.1%}", se_tau),
        Estimate(
            "regulator.dead_time_s",
            dead,
            bool(se_dead < 0.1),
            basis
            if se_dead < 0.1
            else f"{basis}; but a dead time of {dead * 1e3:.0f} ms is not resolved at "
            f"{rec.fps:g} Hz (rel. s.e. {se_dead:.0%}): default kept",
            f"rel. s.e. {se_dead:.1%}",
            se_dead,
        ),
        Estimate(
            "board.pwm_high_mv",
            int(round(board["pwm_high_mv"] * float(gains.mean()))),
            True,
            f"{basis}: steady-state pressure per duty = {gains.mean():.4f} × nominal (the units' gain)",
            f"gains {', '.join(f'{g:.4f}' for g in gains)}",
        ),
        Estimate(
            "pressure_sensor.offset",
            ps["offset"],
            False,
            f"{basis}: the affine map reads {offsets.mean():+.2f} kPa at zero command, but the recorded pressure "
            "at rest does not depend on the sensor's transfer offset: default kept",
        ),
    ]
    if not out[1].identified:
        out[1].value = reg["dead_time_s"]
        for m in models:  # re-emulation uses what is written
            m.dead_time_s = reg["dead_time_s"]
    # the per-unit spreads: zero for one unit (its values are written exactly), else the spread seen
    k = len(models)
    out.append(
        Estimate(
            "regulator.gain_error_fs",
            float(np.sqrt(3) * gains.std() / gains.mean()) if k > 1 else 0.0,
            True,
            "per-unit gain spread across channels (uniform ±x: √3·std)" if k > 1 else "one unit: its gain is written",
        )
    )
    out.append(Estimate("pressure_sensor.offset_spread_fs", 0.0, True, "the offset does not show in the recording"))
    noise = float(np.median([s["noise_kpa"] for s in stats]))
    out.append(_pressure_noise(noise, defaults, "residual of the regulator fit"))
    return out, models
