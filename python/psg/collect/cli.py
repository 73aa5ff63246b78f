"""``psg-collect``: record episodes of the gripper, from the rig or the emulator, into a dataset.

Exit codes:
  0    every episode recorded completely
  1    unexpected error (the message says what)
  2    usage error (bad flags)
  3    the port is missing or busy, or the bridge cannot open a source: nothing written
  4    the dataset directory cannot be used (exists without --resume, mismatch on
       resume, locked by another process, does not parse)
  5    the link was lost mid-episode: the episode is saved up to the disconnect and marked
  130  stopped by SIGINT, 143 stopped by SIGTERM: the episode is vented and saved
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

from psg.dataset import DatasetError, DatasetWriter
from psg.features import GRIPPER, N_FINGERS

from .actuation import make_pattern
from .display import LiveDisplay
from .mapping import RowMapper, gripper_sources
from .session import EpisodeLoop, EpisodeResult, Stopper

EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_PORT, EXIT_DATASET, EXIT_DISCONNECT = 0, 1, 2, 3, 4, 5
SCENARIOS = ("osc-free", "osc-tip", "rand-free", "rand-tip")
MODEMMANAGER_HINT = (
    "hint: on Linux, ModemManager probes new ttyACM ports with AT commands and can hold them for about 10 s. "
    "Wait and retry, or add a udev rule for the board (idVendor 04b4) that sets ENV{ID_MM_DEVICE_IGNORE}=\"1\"."
)


class PortError(Exception):
    """The device port is missing, busy or cannot be opened."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="psg-collect", description=__doc__.split("\n\n")[0], epilog=__doc__.split("\n\n", 1)[1], formatter_class=argparse.RawDescriptionHelpFormatter)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--port", help="device port: a path (/dev/ttyACM0, a pty) or a URL (socket://HOST:PORT)")
    src.add_argument("--emulate", action="store_true", help="record from the built-in emulator through the full byte path")
    p.add_argument("--scenario", choices=SCENARIOS + ("all",), required=True, help="actuation x behaviour; 'all' records the four in turn")
    n = p.add_mutually_exclusive_group()
    n.add_argument("--duration", type=float, metavar="SECONDS", help="episode length in seconds (at --rate)")
    n.add_argument("--samples", type=int, metavar="N", help="episode length in samples (default 12000, the paper's)")
    p.add_argument("--rate", type=float, default=10.0, help="sampling rate, Hz (default 10)")
    p.add_argument("--out", required=True, help="dataset directory")
    p.add_argument("--seed", type=int, default=0, help="seed of the actuation pattern (and the emulator)")
    p.add_argument("--resume", action="store_true", help="add episodes to an existing dataset (fps, features, calibration must match)")
    p.add_argument("--max-pressure", type=float, default=290.0, metavar="KPA", help="pressure limit the bridge enforces, kPa gauge (default 290)")
    p.add_argument("--loadcell", help="rdt://HOST[:PORT] | can:INTERFACE:CHANNEL | none (default with --emulate: the emulator's)")
    p.add_argument("--mocap", help="natnet://HOST | none (default with --emulate: the emulator's)")
    p.add_argument("--calibration", type=Path, help="calibration TOML for the bridge; its hash is stored and checked on --resume")
    p.add_argument("--virtual-time", action="store_true", help="with --emulate: run in virtual time (as fast as the CPU allows)")
    p.add_argument("--duty-min", type=float, default=0.50, help="lowest commanded duty, fraction (default 0.50)")
    p.add_argument("--duty-max", type=float, default=0.78, help="highest commanded duty, fraction (default 0.78)")
    p.add_argument("--period-min", type=float, default=20.0, help="oscillatory: shortest cycle, s")
    p.add_argument("--period-max", type=float, default=60.0, help="oscillatory: longest cycle, s")
    p.add_argument("--hold-min", type=float, default=1.0, help="random: shortest hold of one level, s")
    p.add_argument("--hold-max", type=float, default=5.0, help="random: longest hold, s")
    p.add_argument("--on-disconnect", choices=["exit", "reconnect"], default="exit", help="after a lost link: exit (code 5) or reconnect and go on in a new episode")
    p.add_argument("--reconnect-timeout", type=float, default=30.0, metavar="SECONDS", help="how long to keep trying to reconnect")
    p.add_argument("--quiet", action="store_true", help="no live display; print one JSON summary at the end")
    return p


def _bridge() -> Any:
    try:
        from psg import _psg_io
    except ImportError as e:  # pragma: no cover - a broken install
        raise PortError(f"the native bridge psg._psg_io does not load ({e}); run `make dev`") from None
    if not hasattr(_psg_io, "Sampler"):
        raise PortError("this build of psg._psg_io has no Sampler (the bridge is not built in); run `make dev`")
    return _psg_io


def _none(url: str | None) -> str | None:
    return None if url in (None, "", "none") else url


def _check_port(port: str) -> None:
    """Fail early, before anything is written, on a path that does not exist or is held."""
    if "://" in port:
        return
    if not os.path.exists(port):
        raise PortError(f"port {port} does not exist (is the board plugged in? `ls /dev/ttyACM*`)")
    if not os.access(port, os.R_OK | os.W_OK):
        raise PortError(f"port {port}: permission denied (add yourself to the 'dialout' group)")


def calibration_hash(path: Path | None) -> str:
    if path is None:
        return "default"
    try:
        return "sha256:" + hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError as e:
        raise PortError(f"calibration file {path}: {e}") from None


class Rig:
    """The sources of one session: the emulator (when asked for) and the sampler."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        if not args.emulate:
            _check_port(args.port)
        self.io = _bridge()
        self.emulator = None
        self.port, self.loadcell, self.mocap = args.port, _none(args.loadcell), _none(args.mocap)
        if args.emulate:
            kw: dict[str, Any] = {"seed": args.seed, "robot": "psg", "behaviour": "free"}
            if args.virtual_time:
                kw["virtual_time"] = True
            try:
                self.emulator = self.io.Emulator(**kw)
            except TypeError as e:
                raise PortError(f"this emulator build does not support these options ({e})") from None
            self.emulator.start()
            ep = self.emulator.endpoints()
            self.port = ep["psoc"]
            self.loadcell = ep.get("rdt") if args.loadcell is None else self.loadcell
            self.mocap = ep.get("natnet") if args.mocap is None else self.mocap
        self.sampler = self.open_sampler()

    def open_sampler(self) -> Any:
        a = self.args
        kw: dict[str, Any] = {"rate_hz": a.rate, "max_pressure_kpa": a.max_pressure, "loadcell": self.loadcell, "mocap": self.mocap}
        if a.calibration is not None:
            kw["calibration"] = str(a.calibration)
        if self.emulator is not None and a.virtual_time and hasattr(self.emulator, "clock"):
            kw["clock"] = self.emulator.clock()
        try:
            s = self.io.Sampler(self.port, **kw)
            s.start()
        except (OSError, getattr(self.io, "PsgError", OSError)) as e:
            msg = str(e)
            busy = any(w in msg.lower() for w in ("busy", "ebusy", "locked", "exclusive"))
            raise PortError(f"cannot open the device at {self.port}: {msg}" + ("\n" + MODEMMANAGER_HINT if busy or "ttyACM" in str(self.port) else "")) from None
        return s

    def set_behaviour(self, behaviour: str) -> None:
        if self.emulator is not None:
            self.emulator.set_behaviour(behaviour)  # places or removes the contact bulb

    def close(self) -> None:
        for part in (self.sampler, self.emulator):
            if part is not None:
                try:
                    part.stop()
                except Exception:  # already stopped or the link is gone
                    pass


def _firmware(sampler: Any) -> dict[str, Any]:
    info = getattr(sampler, "info", None)
    info = info() if callable(info) else info
    return dict(info) if isinstance(info, dict) else {"info": str(info)}


def _install_signals(stopper: Stopper) -> None:
    def handler(signum: int, _frame: Any) -> None:
        stopper.request(signal.Signals(signum).name)

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)


def record(args: argparse.Namespace, rig: Rig, writer: DatasetWriter, stopper: Stopper, display: LiveDisplay) -> tuple[list[EpisodeResult], int]:
    target = args.samples if args.samples is not None else (round(args.duration * args.rate) if args.duration is not None else 12000)
    scenarios = list(SCENARIOS) if args.scenario == "all" else [args.scenario]
    results: list[EpisodeResult] = []
    for k, scenario in enumerate(scenarios):
        actuation, behaviour = scenario.split("-")
        rig.set_behaviour(behaviour)
        remaining = target
        while remaining > 0 and stopper.reason is None:
            seed = args.seed + k
            pattern = make_pattern(actuation, n_channels=N_FINGERS, seed=seed, low=args.duty_min, high=args.duty_max,
                                   period_min_s=args.period_min, period_max_s=args.period_max, hold_min_s=args.hold_min, hold_max_s=args.hold_max)
            mapper = RowMapper(GRIPPER, list(rig.sampler.columns), list(rig.sampler.sources), gripper_sources(), N_FINGERS)
            meta = {
                "scenario": scenario,
                "behaviour": behaviour,
                "seed": seed,
                "firmware": _firmware(rig.sampler),
                "source": "emulator" if args.emulate else "rig",
                "virtual_time": bool(args.virtual_time),
                "max_pressure_kpa": args.max_pressure,
                "unmapped_features": mapper.unmapped,
            }
            res = EpisodeLoop(rig.sampler, writer, mapper, pattern, args.rate, remaining, meta, display, stopper).run()
            results.append(res)
            remaining -= res.entry["sample_count"]
            if not res.disconnected:
                break
            if args.on_disconnect == "exit" or not _reconnect(rig, args.reconnect_timeout, stopper):
                return results, EXIT_DISCONNECT
    if stopper.reason is not None:
        return results, 128 + int(getattr(signal, stopper.reason, signal.SIGINT))
    return results, EXIT_OK


def _reconnect(rig: Rig, timeout_s: float, stopper: Stopper) -> bool:
    try:
        rig.sampler.stop()
    except Exception:
        pass
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and stopper.reason is None:
        try:
            rig.sampler = rig.open_sampler()
            return True
        except PortError:
            time.sleep(1.0)  # retry pacing against a device being re-plugged, not synchronisation
    return False


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.virtual_time and not args.emulate:
        parser.error("--virtual-time needs --emulate")
    if (args.samples is not None and args.samples < 1) or (args.duration is not None and args.duration <= 0) or not 0 < args.rate <= 1000:
        parser.error("--samples/--duration must be positive and --rate in (0, 1000]")
    stopper = Stopper()
    _install_signals(stopper)
    rig = None
    results: list[EpisodeResult] = []
    code = EXIT_ERROR
    error = None
    try:
        cal = calibration_hash(args.calibration)
        rig = Rig(args)  # the port first: a missing or busy port writes nothing
        with DatasetWriter(args.out, fps=args.rate, quality=RowMapper(GRIPPER, list(rig.sampler.columns), list(rig.sampler.sources), gripper_sources(), N_FINGERS).quality,
                           calibration_hash=cal, resume=args.resume) as writer, LiveDisplay(enabled=not args.quiet) as display:
            results, code = record(args, rig, writer, stopper, display)
    except PortError as e:
        error, code = str(e), EXIT_PORT
    except DatasetError as e:
        error, code = str(e), EXIT_DATASET
    except ValueError as e:
        error, code = str(e), EXIT_USAGE
    finally:
        if rig is not None:
            rig.close()
    if error:
        print(f"psg-collect: error: {error}", file=sys.stderr)
    if args.quiet:
        print(json.dumps({"exit_code": code, "out": args.out, "error": error, "episodes": [r.summary() for r in results]}))
    elif results:
        for r in results:
            s = r.summary()
            print(f"episode {s['episode_index']} {s['scenario']}: {s['sample_count']} samples, {s['end_reason']}"
                  f"{'' if s['complete'] else ' (incomplete)'}, drops {s['drops']}, overruns {s['overruns']}, CRC errors {s['crc_errors']}")
    return code


if __name__ == "__main__":
    sys.exit(main())
