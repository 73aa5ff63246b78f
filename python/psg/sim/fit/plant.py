"""The fit, group by group: regulator, bending and flex, sensors, contact; then the two
whole-plant refinements; the result is the config text and the list of estimates."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from . import bending, contact, refine, regulator, sensors
from .config import defaults as default_values
from .config import render
from .estimate import Estimate
from .recording import Recording
from .regulator import RegulatorModel

# keys the data never determine here, with the reason the report gives
NOT_IDENTIFIABLE = {
    "finger.natural_hz": "the bending's 3 Hz dynamics are not resolved at the recording's rate",
    "finger.damping_ratio": "the bending's dynamics are not resolved at the recording's rate",
    "flex.relax_fraction": "the sensor's relaxation is confounded with the finger's creep",
    "contact.normal_stiffness": "the blocked force is set by the moment balance; the pad's indentation is not observed",
    "contact.friction": "needs slip events that the force magnitude alone does not show",
    "regulator.deadband_fs": "below the pressure noise",
    "regulator.hysteresis_fs": "below the pressure noise",
    "wear.slip_tau_s": "only the slide's early rate shows within one recording (slip_max_mm carries it)",
    "wear.softening_max": "its force fall is confounded with the slide's",
    "wear.softening_tau_s": "its force fall is confounded with the slide's",
    "wear.flex_drift_tau_s": "only the drift's early rate shows within one recording (flex_drift_max carries it)",
    "wear.exposure_ref_n": "a scale of the exposure: only its ratio to the time constants matters",
    "hysteresis.switch_rad": "the reversal's width is below the marker noise at 10 Hz",
}


def infer_robot(rec: Recording) -> str:
    return "psf" if rec.n_channels == 1 else "psg"


@dataclass
class FitResult:
    robot: str  # the emulator robot the config is for
    estimates: list[Estimate]  # every parameter looked at, in report order
    values: dict[str, Any]  # the keys written ("section.key" -> value)
    config_text: str  # the config file
    regulators: list[RegulatorModel]  # per channel (re-emulation of a data set without duties)


def fit(rec: Recording, robot: str | None = None, refine_by_simulation: bool = True) -> FitResult:
    robot = robot or infer_robot(rec)
    want = 1 if robot == "psf" else 3
    if rec.n_channels != want:
        from .recording import FitDataError

        raise FitDataError(f"--robot {robot} has {want} channel(s), the data set {rec.n_channels}")
    d = default_values()
    ests, regs = regulator.identify(rec, d)
    bend, _ = bending.identify(rec, d, regs)
    ests += bend + sensors.identify(rec, d) + contact.identify(rec)
    values: dict[str, Any] = {
        "robot": robot,
        "finger.bending_stiffness_nmm_per_rad": d["finger"]["bending_stiffness_nmm_per_rad"],
    }
    values.update({e.key: e.value for e in ests if e.written and e.identified})
    header = f"# Fitted by `python -m psg.sim fit` to {rec.root.name} ({rec.n_samples} samples, robot {robot}).\n"

    def text(v: dict) -> str:
        return render(v, header)

    def adopt(e: Estimate | None) -> None:
        """Put a refined estimate in place of the first one (and its value into the config)."""
        nonlocal ests
        if e is None:
            return
        ests = [x for x in ests if x.key != e.key] + [e]
        if e.identified:
            values[e.key] = e.value

    if refine_by_simulation:
        for e in refine.regulator_gain_offset(rec, robot, values, text, regs):
            adopt(e)
        adopt(tau := refine.regulator_tau(rec, robot, values, text, regs))
        if tau is not None:
            for m in regs:
                m.tau_s = tau.value
        static = {e.key: e for e in ests}
        for e in refine.bending_map(rec, robot, values, text, regs):
            if not e.identified:  # too uncertain by simulation: the static fit's value, or the default
                first = static.get(e.key)
                e.value = first.value if first is not None and first.identified else e.value
                e.identified = first is not None and first.identified
                e.basis += "; the static fit's value kept" if e.identified else ""
            adopt(e)
        adopt(refine.bending_stiffness(rec, robot, values, text, regs))
        for e in refine.contact_wear(rec, robot, values, text, regs):
            adopt(e)
        # the wear moved the tip's mean force: match the stiffness to it again
        adopt(refine.bending_stiffness(rec, robot, values, text, regs))
    if not any(e.key == "finger.bending_stiffness_nmm_per_rad" for e in ests):
        ests.append(
            Estimate(
                "finger.bending_stiffness_nmm_per_rad",
                d["finger"]["bending_stiffness_nmm_per_rad"],
                False,
                "no tip-contact episode with force" if refine_by_simulation else "simulation refinement off",
            )
        )
    for key, why in NOT_IDENTIFIABLE.items():
        sec, name = key.split(".")
        if sec in d and name in d[sec]:
            ests.append(Estimate(key, d[sec][name], False, why))
    return FitResult(robot, ests, values, text(values), regs)
