"""``CollectConfig``: every psg-collect setting, typed and validated once, before anything is written.

``psg.collect.cli`` parses argv with argparse and hands the namespace to
:meth:`CollectConfig.from_namespace` exactly once; the rest of psg-collect reads only
this frozen dataclass. Every check that argv alone can decide happens here, so a usage
error (exit 2) never leaves a dataset directory behind.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

from psg import PsgError

SCENARIOS = ("osc-free", "osc-tip", "rand-free", "rand-tip")  # actuation x behaviour
DEFAULT_SAMPLES = 12000  # the paper's episode length (20 min at 10 Hz)
MAX_RATE_HZ = 1000.0  # the sampler's ceiling


class UsageError(PsgError, ValueError):
    """An argument (or a combination of them) that can never work; psg-collect exits 2."""


@dataclass(frozen=True)
class CollectConfig:
    port: str | None  # device path or socket://HOST:PORT; None with --emulate
    emulate: bool  # record from the built-in emulator
    robot: str | None  # "psg" or "psf"; None: psg with --emulate, else the board's INFO decides
    scenarios: tuple[str, ...]  # the episodes to record, in order (--scenario all: the four)
    samples: int  # samples per scenario (>= 1), from --samples or round(--duration x --rate)
    rate: float  # sampling rate, Hz, in (0, MAX_RATE_HZ]
    out: Path  # dataset directory
    seed: int  # seed of the actuation pattern (scenario k uses seed + k) and of the emulator
    resume: bool  # add episodes to an existing dataset
    max_pressure: float  # pressure limit the bridge enforces, kPa gauge (> 0)
    loadcell: str | None  # as given: None = the default (the emulator's RDT), "none" = no load cell, else a URL
    mocap: str | None  # as given: None = the default (the emulator's NatNet), "none" = no mocap, else a URL
    calibration: Path | None  # calibration TOML for the bridge, or None for the built-in one
    sim_config: Path | None  # with --emulate: the emulator's config TOML, or None for the shipped one
    virtual_time: bool  # with --emulate: run as fast as the CPU allows
    duty_min: float  # lowest commanded duty, fraction in [0, 1]
    duty_max: float  # highest commanded duty, fraction in [duty_min, 1]
    period_min: float  # oscillatory pattern: shortest cycle, s (> 0)
    period_max: float  # oscillatory pattern: longest cycle, s (>= period_min)
    hold_min: float  # random pattern: shortest hold of one level, s (> 0)
    hold_max: float  # random pattern: longest hold, s (>= hold_min)
    on_disconnect: str  # "exit" (code 5) or "reconnect" after a lost link
    reconnect_timeout: float  # s to keep trying to reconnect (>= 0)
    quiet: bool  # no live display; one JSON summary at the end
    no_tare: bool  # skip the load-cell tare (bias) at the start of each episode

    @classmethod
    def from_namespace(cls, a: argparse.Namespace) -> CollectConfig:
        """The validated config of parsed flags; ``UsageError`` names the first bad one."""
        if a.virtual_time and not a.emulate:
            raise UsageError("--virtual-time needs --emulate")
        if not 0 < a.rate <= MAX_RATE_HZ:
            raise UsageError(f"--rate must be in (0, {MAX_RATE_HZ:g}] Hz, got {a.rate:g}")
        if a.samples is not None:
            samples = a.samples
            if samples < 1:
                raise UsageError(f"--samples must be at least 1, got {samples}")
        elif a.duration is not None:
            samples = round(a.duration * a.rate)
            if samples < 1:  # 0.01 s at 10 Hz would record nothing and still exit 0
                raise UsageError(
                    f"--duration {a.duration:g} s at --rate {a.rate:g} Hz is {a.duration * a.rate:g} samples; "
                    f"give at least {1 / a.rate:g} s"
                )
        else:
            samples = DEFAULT_SAMPLES
        if not 0 <= a.seed < 2**63:  # the emulator's and the patterns' seeds are unsigned 64-bit
            raise UsageError(f"--seed must be in [0, 2**63), got {a.seed}")
        if a.max_pressure <= 0:
            raise UsageError(f"--max-pressure must be positive, got {a.max_pressure:g}")
        if not 0 <= a.duty_min <= a.duty_max <= 1:
            raise UsageError(f"need 0 <= --duty-min <= --duty-max <= 1, got {a.duty_min:g} and {a.duty_max:g}")
        for lo, hi, name in ((a.period_min, a.period_max, "period"), (a.hold_min, a.hold_max, "hold")):
            if not 0 < lo <= hi:
                raise UsageError(f"need 0 < --{name}-min <= --{name}-max, got {lo:g} and {hi:g}")
        if a.reconnect_timeout < 0:
            raise UsageError(f"--reconnect-timeout must be >= 0, got {a.reconnect_timeout:g}")
        out = Path(a.out)
        if out.exists() and not out.is_dir():
            raise UsageError(f"--out {out}: exists and is not a directory")
        sim_config = getattr(a, "sim_config", None)
        if sim_config is not None and not a.emulate:
            raise UsageError("--sim-config needs --emulate (a real rig is configured on the rig)")
        if sim_config is not None and not Path(sim_config).is_file():
            raise UsageError(f"--sim-config {sim_config}: no such file")
        if a.calibration is not None and not Path(a.calibration).is_file():
            raise UsageError(f"--calibration {a.calibration}: no such file")
        return cls(
            port=a.port,
            emulate=bool(a.emulate),
            robot=a.robot,
            scenarios=SCENARIOS if a.scenario == "all" else (a.scenario,),
            samples=int(samples),
            rate=float(a.rate),
            out=out,
            seed=int(a.seed),
            resume=bool(a.resume),
            max_pressure=float(a.max_pressure),
            loadcell=a.loadcell,
            mocap=a.mocap,
            calibration=None if a.calibration is None else Path(a.calibration),
            sim_config=None if sim_config is None else Path(sim_config),
            virtual_time=bool(a.virtual_time),
            duty_min=float(a.duty_min),
            duty_max=float(a.duty_max),
            period_min=float(a.period_min),
            period_max=float(a.period_max),
            hold_min=float(a.hold_min),
            hold_max=float(a.hold_max),
            on_disconnect=a.on_disconnect,
            reconnect_timeout=float(a.reconnect_timeout),
            quiet=bool(a.quiet),
            no_tare=bool(a.no_tare),
        )
