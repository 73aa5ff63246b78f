"""``psg-collect``: record episodes of the gripper (or the single finger, --robot psf), from the rig or the emulator, into a dataset.

Exit codes:
  0    every episode recorded completely
  1    unexpected error (the message says what); or the vented pressure did not settle in
       time: for the atmospheric reference at start (still for 1 s within 10 s, see
       docs/protocol.md 4.1; nothing written) or for the load cell's tare (see --no-tare);
       or an episode ended early for no reason below (the sampler stopped by itself):
       what was recorded is saved and marked
  2    usage error (bad flags)
  3    the port is missing or busy, or the bridge cannot open a source: nothing written
  4    the dataset directory cannot be used (exists without --resume, mismatch on
       resume, locked by another process, does not parse)
  5    the link was lost mid-episode: the episode is saved up to the disconnect and marked
       incomplete. Also with --on-disconnect reconnect, even when the recording went on
       in new episodes after the reconnect: not every episode is complete; and when the
       recording cannot go on after the reconnect: the board that came back reports
       another INFO than the recording began with (another board, or its calibration
       constants changed: the message names the fields), or its vented pressure did not
       settle for a new atmospheric reference. The episodes before are kept
  6    the board vented by itself (watchdog or overpressure FAULT): saved, marked, nothing re-commanded
       (also when it did so while the load cell was being tared: nothing recorded then)
  130  stopped by SIGINT, 143 stopped by SIGTERM: the episode is vented and saved

Load cell (--loadcell):
  rdt://HOST[:PORT]                 ATI RDT over UDP, read by the bridge (Rust)
  can:INTERFACE:CHANNEL[@HOST[:PORT]][?base_id=ID&cpf=N&cpt=N&timeout=S&rate=HZ]
                                    ATI Net F/T CAN layout through python-can; a thread
                                    requests samples at rate HZ (default max(50, 2 x --rate))
                                    and pushes them into the bridge's sampler
    can:socketcand:can0@127.0.0.1:29536   python-can's socketcand client (needs HOST[:PORT])
    can:socketcand:can0                    with --emulate: the emulator's socketcand server
    can:socketcan:can0                     a Linux SocketCAN interface
  none                              no load cell: the forces are missing (NaN) and flagged
  base_id is the box's base CAN ID (default 0x100, the emulator's with --emulate); cpf/cpt
  are its counts per N / N·m (32 / 1000). A box that stops answering leaves the forces
  missing and flagged stale, never interpolated. Real time only (not --virtual-time)."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

from psg import PsgError
from psg.collect.robots import DEFAULT_ROBOT, ROBOTS, Robot, robot_for_device, sampler_sources
from psg.collect.robots import robot as robot_named
from psg.dataset import DatasetError, DatasetWriter, QualitySpec
from psg.util.argtypes import finite_float

from .actuation import make_pattern
from .config import SCENARIOS, CollectConfig, UsageError
from .display import LiveDisplay
from .mapping import RowMapper
from .session import EpisodeLoop, EpisodeResult, Stopper
from .tare import DeviceVentedDuringTare, TareConfig, TareError, tare_loadcell

if TYPE_CHECKING:  # the bridge and python-can load only when a recording starts
    from psg._psg_io import Sampler
    from psg.peripherals import CanLoadCellFeeder

EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_PORT, EXIT_DATASET, EXIT_DISCONNECT, EXIT_DEVICE_VENT = 0, 1, 2, 3, 4, 5, 6


class PortError(PsgError):
    """The device port is missing, busy or cannot be opened."""


class PressureNotSettledError(PsgError):
    """The vented pressure was not still in time for the atmospheric reference (exit 1)."""


class RecordingCutError(PsgError):
    """After a reconnect the recording cannot go on (another board, or no settled
    reference); the episodes before are kept (exit 5)."""


# INFO keys that are the host's, not the board's: they may differ across a reconnect.
HOST_INFO_KEYS = frozenset({"port", "atmospheric_kpa", "atmosphere_settle_s", "atmosphere_samples"})


def board_info(sampler: Sampler) -> dict[str, Any]:
    """What the board reported (INFO) and the limits built from it and the calibration."""
    return {k: v for k, v in _firmware(sampler).items() if k not in HOST_INFO_KEYS}


def board_difference(before: dict[str, Any], after: dict[str, Any]) -> str:
    """``key before -> after`` for every field that differs (empty when none)."""
    keys = sorted(set(before) | set(after))
    return ", ".join(f"{k} {before.get(k)} -> {after.get(k)}" for k in keys if before.get(k) != after.get(k))


def atmosphere_meta(sampler: Sampler) -> dict[str, Any] | None:
    """The episode's atmospheric reference: the one in use (re-taken after a reconnect),
    how long the vented pressure took to be still, and the stillness rule."""
    info = _firmware(sampler)
    if "atmospheric_kpa" not in info:
        return None
    now = (sampler.stats() or {}).get("atmosphere") or {}
    settle = now.get("settle_s", info.get("atmosphere_settle_s"))
    return {
        "kpa": [round(float(v), 4) for v in now.get("atmospheric_kpa", info["atmospheric_kpa"])],
        "source": "captured" if settle is not None else "configured",  # configured: the calibration's atmospheric_kpa
        "settle_s": None if settle is None else round(float(settle), 4),
        "samples": now.get("samples", info.get("atmosphere_samples")),
        "still_kpa": info.get("atmosphere_still_kpa"),
        "still_s": info.get("atmosphere_still_s"),
    }


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="psg-collect",
        description=__doc__.split("\n\n")[0],
        epilog=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--port", help="device port: a path (/dev/ttyACM0, a pty) or a URL (socket://HOST:PORT)")
    src.add_argument(
        "--emulate", action="store_true", help="record from the built-in emulator through the full byte path"
    )
    p.add_argument(
        "--robot",
        choices=sorted(ROBOTS),
        help="psg (3-finger gripper) or psf (single finger); sets the feature layout "
        "(default: psg with --emulate; with --port, the robot whose channel count INFO reports)",
    )
    p.add_argument(
        "--scenario",
        choices=SCENARIOS + ("all",),
        required=True,
        help="actuation x behaviour; 'all' records the four in turn",
    )
    n = p.add_mutually_exclusive_group()
    n.add_argument("--duration", type=finite_float, metavar="SECONDS", help="episode length in seconds (at --rate)")
    n.add_argument("--samples", type=int, metavar="N", help="episode length in samples (default 12000, the paper's)")
    p.add_argument("--rate", type=finite_float, default=10.0, help="sampling rate, Hz (default 10)")
    p.add_argument("--out", required=True, help="dataset directory")
    p.add_argument("--seed", type=int, default=0, help="seed of the actuation pattern (and the emulator)")
    p.add_argument(
        "--resume",
        action="store_true",
        help="add episodes to an existing dataset (fps, features, calibration must match)",
    )
    p.add_argument(
        "--max-pressure",
        type=finite_float,
        default=290.0,
        metavar="KPA",
        help="pressure limit the bridge enforces, kPa gauge (default 290)",
    )
    p.add_argument(
        "--loadcell",
        help="rdt://HOST[:PORT] | can:INTERFACE:CHANNEL[@HOST[:PORT]][?...] | none "
        "(default with --emulate: the emulator's RDT; see 'Load cell' below)",
    )
    p.add_argument("--mocap", help="natnet://HOST | none (default with --emulate: the emulator's)")
    p.add_argument(
        "--calibration", type=Path, help="calibration TOML for the bridge; its hash is stored and checked on --resume"
    )
    p.add_argument(
        "--sim-config",
        type=Path,
        metavar="PLANT.TOML",
        help="with --emulate: the emulator's config (firmware_sim/config/psg.toml documents it; "
        "python -m psg.sim fit writes one fitted to a recording); checked before anything is written",
    )
    p.add_argument(
        "--virtual-time", action="store_true", help="with --emulate: run in virtual time (as fast as the CPU allows)"
    )
    p.add_argument("--duty-min", type=finite_float, default=0.50, help="lowest commanded duty, fraction (default 0.50)")
    p.add_argument(
        "--duty-max", type=finite_float, default=0.78, help="highest commanded duty, fraction (default 0.78)"
    )
    p.add_argument("--period-min", type=finite_float, default=20.0, help="oscillatory: shortest cycle, s")
    p.add_argument("--period-max", type=finite_float, default=60.0, help="oscillatory: longest cycle, s")
    p.add_argument("--hold-min", type=finite_float, default=1.0, help="random: shortest hold of one level, s")
    p.add_argument("--hold-max", type=finite_float, default=5.0, help="random: longest hold, s")
    p.add_argument(
        "--on-disconnect",
        choices=["exit", "reconnect"],
        default="exit",
        help="after a lost link: exit (code 5) or reconnect and go on in a new episode (the exit code is still 5)",
    )
    p.add_argument(
        "--reconnect-timeout",
        type=finite_float,
        default=30.0,
        metavar="SECONDS",
        help="how long to keep trying to reconnect",
    )
    p.add_argument(
        "--no-tare",
        action="store_true",
        help="do not tare the load cell at the start of each episode (by default: fingers "
        "vented, pressure still for 0.5 s, then the RDT or Net F/T CAN bias; recorded in the episode's 'tare')",
    )
    p.add_argument("--quiet", action="store_true", help="no live display; print one JSON summary at the end")
    return p


def _bridge() -> ModuleType:
    """The native bridge, imported here so that ``--help`` works without it."""
    try:
        from psg import _psg_io
    except ImportError as e:  # pragma: no cover - a broken install
        raise PortError(f"the native bridge psg._psg_io does not load ({e}); run `make dev`") from None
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


def _check_source_url(url: str | None, flag: str, schemes: tuple[str, ...], *, can_ok: bool = False) -> None:
    if url is None or (can_ok and url.startswith("can:")):
        return
    if not url.startswith(tuple(f"{s}://" for s in schemes)):
        raise PortError(
            f"{flag} {url}: expected "
            + " or ".join(f"{s}://HOST[:PORT]" for s in schemes)
            + (" or can:INTERFACE:CHANNEL[@HOST[:PORT]]" if can_ok else "")
            + " or none"
        )


def _start_can_loadcell(
    io: ModuleType, url: str, sampler_rate_hz: float, emulator: dict[str, Any] | None
) -> CanLoadCellFeeder:
    """Open the Net F/T CAN load cell through python-can and start the thread that pushes
    its readings into an ExternalFeed for the sampler; PortError if it cannot be reached."""
    from psg.peripherals import LOADCELL_CHANNELS, CanLoadCellConfig, CanLoadCellFeeder

    defaults: dict[str, Any] = {}
    if emulator is not None:  # with --emulate, what the URL leaves out is the emulator's
        defaults = {
            "endpoint": emulator["socketcand"],
            "channel": emulator["can_bus"],
            "base_id": emulator["can_base_id"],
        }
    try:
        config = CanLoadCellConfig.from_url(url, **defaults)
    except ValueError as e:
        raise PortError(f"--loadcell: {e}") from None
    feed = io.ExternalFeed("loadcell", list(LOADCELL_CHANNELS))
    feeder = CanLoadCellFeeder(
        config, feed, rate_hz=config.request_rate_hz or min(500.0, max(50.0, 2 * sampler_rate_hz))
    )
    try:
        feeder.start()
    except Exception as e:  # python-can raises its own errors, OSError or ValueError for a bad interface
        where = f" at {config.host}:{config.port}" if config.interface == "socketcand" else ""
        raise PortError(
            f"--loadcell {url}: cannot open the python-can bus (interface {config.interface!r}, "
            f"channel {config.channel!r}{where}): {type(e).__name__}: {e}"
        ) from None
    return feeder


def calibration_hash(io: ModuleType, path: Path | None, n_channels: int) -> str:
    """The dataset's one calibration hash (info.json ``calibration_hash``): the bridge's hash of
    the calibration's canonical JSON, so two files meaning the same calibration hash the same;
    without a file, that of the nominal calibration for ``n_channels``."""
    try:
        cal = io.Calibration.from_path(path) if path is not None else io.Calibration.default_gripper(n_channels)
    except io.ConfigError as e:
        raise PortError(f"calibration file {path}: {e}") from None
    return cal.hash()


def _open_error(port: str, e: Exception) -> PortError:
    from psg._psg_io import MODEM_MANAGER_HINT

    msg = str(e)
    busy = any(w in msg.lower() for w in ("busy", "ebusy", "locked", "exclusive"))
    hint = busy and MODEM_MANAGER_HINT not in msg  # the bridge's own busy message already carries it
    return PortError(f"cannot open the device at {port}: {msg}" + (f"\nhint: {MODEM_MANAGER_HINT}" if hint else ""))


class Rig:
    """Real time: one sampler for the session, on the rig or on the emulator started here.

    ``episode_sampler`` places or removes the emulator's contact bulb and hands back the
    running sampler; the episode loop commands the duties (``live``)."""

    live = True

    def __init__(self, cfg: CollectConfig) -> None:
        self.cfg = cfg
        self.port, self.loadcell, self.mocap = cfg.port, _none(cfg.loadcell), _none(cfg.mocap)
        if not cfg.emulate:
            _check_port(cfg.port)
        _check_source_url(self.loadcell, "--loadcell", ("rdt",), can_ok=True)
        _check_source_url(self.mocap, "--mocap", ("natnet",))
        self.io = _bridge()
        self.emulator = None
        self.sampler: Sampler | None = None
        self.can_feeder: CanLoadCellFeeder | None = None  # the python-can thread behind a can: load cell
        ep: dict[str, Any] | None = None
        if cfg.emulate:
            try:
                self.emulator = self.io.Emulator(
                    None if cfg.sim_config is None else str(cfg.sim_config),
                    seed=cfg.seed,
                    robot=cfg.robot or DEFAULT_ROBOT,
                    behaviour="free",
                )
                self.emulator.start()
            except (OSError, self.io.PsgError) as e:
                raise PortError(f"cannot start the emulator: {e}") from None
            ep = self.emulator.endpoints()
            self.port = ep["psoc"]
            self.loadcell = f"rdt://{ep['rdt']}" if cfg.loadcell is None else self.loadcell
            self.mocap = f"natnet://{ep['natnet']}" if cfg.mocap is None else self.mocap
        try:
            if self.loadcell is not None and self.loadcell.startswith("can:"):
                self.can_feeder = _start_can_loadcell(self.io, self.loadcell, cfg.rate, ep)
            self.sampler = self.open_sampler()
        except BaseException:
            self.close()
            raise
        self.board = board_info(self.sampler)  # what every reconnect must find again
        try:  # the layout follows the board: INFO's channel count, checked against --robot
            name = cfg.robot or (DEFAULT_ROBOT if cfg.emulate else None)
            self.robot: Robot = robot_for_device(int(_firmware(self.sampler).get("n_channels", 0)), name)
        except ValueError:
            self.close()
            raise

    @property
    def sources(self) -> list[str]:
        return list(self.sampler.sources)

    def open_sampler(self) -> Sampler:
        a = self.cfg
        # a can: load cell is the feed its python-can thread pushes into (each sampler reads it afresh)
        loadcell = self.can_feeder.feed if self.can_feeder is not None else self.loadcell
        kw: dict[str, Any] = {
            "rate_hz": a.rate,
            "max_pressure_kpa": a.max_pressure,
            "loadcell": loadcell,
            "mocap": self.mocap,
        }
        if a.calibration is not None:
            kw["calibration"] = str(a.calibration)
        try:
            s = self.io.Sampler(self.port, **kw)
            s.start()
        except self.io.PressureNotSettled as e:
            raise PressureNotSettledError(f"atmospheric reference: {e}") from None
        except (OSError, self.io.PsgError) as e:
            raise _open_error(self.port, e) from None
        return s

    def episode_sampler(self, behaviour: str, pattern: Any, target: int, seed: int) -> Any:
        if self.emulator is not None:
            self.emulator.set_behaviour(behaviour)  # places or removes the contact bulb
        return self.sampler

    def end_episode(self, sampler: Any) -> None:
        """The session's sampler keeps running between episodes."""

    def tare(self) -> dict[str, Any]:
        """Vent, wait for still pressure and bias the load cell (see psg.collect.tare)."""
        return tare_loadcell(self.sampler, TareConfig(enabled=not self.cfg.no_tare), can_feeder=self.can_feeder)

    def reconnect(self, timeout_s: float, stopper: Stopper) -> bool:
        """Open a new session (its start re-takes the atmospheric reference from still vented
        pressure) and check that the board is the one the recording began with."""
        try:
            self.sampler.stop()
        except Exception:
            pass
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and stopper.reason is None:
            try:
                self.sampler = self.open_sampler()
            except PortError:
                time.sleep(1.0)  # retry pacing against a device being re-plugged, not synchronisation
                continue
            except PressureNotSettledError as e:
                raise RecordingCutError(f"after the reconnect: {e}") from None
            changed = board_difference(self.board, board_info(self.sampler))
            if changed:
                self.sampler.stop()  # vents; nothing is commanded on a board the calibration is not for
                raise RecordingCutError(
                    f"after the reconnect the board reports another INFO than the recording began with "
                    f"({changed}): another board, or its calibration changed; reopen with its calibration"
                )
            return True
        return False

    def close(self) -> None:
        for part in (self.sampler, self.can_feeder, self.emulator):  # vent first, the emulator last
            if part is not None:
                try:
                    part.stop()
                except Exception:  # already stopped or the link is gone
                    pass


class VirtualRig:
    """Virtual time: per episode, a fresh emulated rig (bulb placed or removed) stepped in
    lockstep with a host sampler, through the full byte path: PSoC frames over an
    in-memory transport, the load cell over RDT/UDP and the mocap over NatNet/UDP on
    127.0.0.1 (``psg._psg_io.virtual_sampler``). The pattern's duties are precomputed
    (it is a pure function of seed and time) and commanded on the sampler thread at
    their ticks, since nothing here may wait on wall time. One ``PlantState`` for the
    run carries the fingers' contact wear from episode to episode, as on a real rig
    (the config's ``wear.carry_across_episodes = false`` starts each one fresh)."""

    live = False  # the sampler thread commands the schedule; at its last tick it vents and stops by itself

    def __init__(self, cfg: CollectConfig) -> None:
        self.cfg = cfg
        for flag, url in (("--loadcell", cfg.loadcell), ("--mocap", cfg.mocap)):
            if _none(url) is not None:
                raise PortError(
                    f"{flag} {url}: with --virtual-time only the emulator's own (default) or none"
                    + (" (python-can cannot be stepped in virtual time)" if url.startswith("can:") else "")
                )
        self.loadcell = cfg.loadcell != "none"
        self.mocap = cfg.mocap != "none"
        self.robot: Robot = robot_named(cfg.robot or DEFAULT_ROBOT)
        self.io = _bridge()
        self.sampler: Sampler | None = None
        self.plant_state = self.io.PlantState()  # the fingers' wear, carried across this run's episodes

    @property
    def sources(self) -> list[str]:
        return ["psoc"] + (["loadcell"] if self.loadcell else []) + (["mocap"] if self.mocap else [])

    def episode_sampler(self, behaviour: str, pattern: Any, target: int, seed: int) -> Any:
        a = self.cfg
        duties = np.array([pattern.duty_at(k / a.rate) for k in range(target)])
        kw: dict[str, Any] = {
            "seed": seed,
            "robot": self.robot.name,
            "behaviour": behaviour,
            "rate_hz": a.rate,
            "ticks": target,
            "loadcell": self.loadcell,
            "mocap": self.mocap,
            "max_pressure_kpa": a.max_pressure,
            "tare": not a.no_tare,
            "plant_state": self.plant_state,
        }
        if a.calibration is not None:
            kw["calibration"] = str(a.calibration)
        if a.sim_config is not None:
            kw["config"] = str(a.sim_config)
        try:
            self.sampler = self.io.virtual_sampler(duties, **kw)
            self.sampler.start()
        except (OSError, self.io.PsgError) as e:
            raise PortError(f"cannot start the virtual-time rig: {e}") from None
        return self.sampler

    def end_episode(self, sampler: Any) -> None:
        sampler.stop()

    def tare(self) -> dict[str, Any]:
        """Each episode's fresh rig starts vented at rest; its RDT bias goes before the first tick."""
        if self.cfg.no_tare or not self.loadcell:
            return {"applied": False, "reason": "--no-tare" if self.cfg.no_tare else "no load cell"}
        return {
            "applied": True,
            "method": "rdt_bias",
            "when": "before the first tick (virtual time: the rig starts vented, at rest)",
        }

    def reconnect(self, timeout_s: float, stopper: Stopper) -> bool:
        return False  # nothing to lose in memory

    def close(self) -> None:
        if self.sampler is not None:
            self.sampler.stop()


def _firmware(sampler: Sampler) -> dict[str, Any]:
    return dict(sampler.info or {})


def _install_signals(stopper: Stopper) -> None:
    def handler(signum: int, _frame: Any) -> None:
        stopper.request(signal.Signals(signum).name)

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)


def record(
    cfg: CollectConfig,
    rig: Rig | VirtualRig,
    writer: DatasetWriter,
    stopper: Stopper,
    display: LiveDisplay,
    results: list[EpisodeResult],
) -> tuple[list[EpisodeResult], int]:
    """Record every scenario; each finished episode is appended to ``results`` at once, so
    an error that ends the recording (RecordingCutError) still reports the episodes kept."""
    target, scenarios = cfg.samples, cfg.scenarios
    lost_link = False  # an episode ended in a disconnect: the exit code says so even after a reconnect
    for k, scenario in enumerate(scenarios):
        actuation, behaviour = scenario.split("-")
        remaining = target
        while remaining > 0 and stopper.reason is None:
            seed = cfg.seed + k
            pattern = make_pattern(
                actuation,
                n_channels=rig.robot.n_channels,
                seed=seed,
                low=cfg.duty_min,
                high=cfg.duty_max,
                period_min_s=cfg.period_min,
                period_max_s=cfg.period_max,
                hold_min_s=cfg.hold_min,
                hold_max_s=cfg.hold_max,
            )
            sampler = rig.episode_sampler(behaviour, pattern, remaining, seed)
            layout = rig.robot.layout
            mapper = RowMapper(
                layout, list(sampler.columns), list(sampler.sources), sampler_sources(rig.robot), rig.robot.n_channels
            )
            meta = {
                "scenario": scenario,
                "behaviour": behaviour,
                "robot": rig.robot.name,
                "seed": seed,
                "firmware": _firmware(sampler),
                "source": "emulator" if cfg.emulate else "rig",
                "virtual_time": bool(cfg.virtual_time),
                "max_pressure_kpa": cfg.max_pressure,
                "unmapped_features": mapper.unmapped,
                "tare": rig.tare(),
                "atmosphere": atmosphere_meta(sampler),  # the gauge reference and its settle time
            }
            try:
                res = EpisodeLoop(
                    sampler, writer, mapper, pattern, cfg.rate, remaining, meta, display, stopper, live=rig.live
                ).run()
            finally:
                rig.end_episode(sampler)
            results.append(res)
            remaining -= res.entry["sample_count"]
            if res.device_vent:  # the board vented itself: stop recording, never re-pressurise
                return results, EXIT_DEVICE_VENT
            if not res.disconnected:
                break
            lost_link = True
            if cfg.on_disconnect == "exit" or not rig.reconnect(cfg.reconnect_timeout, stopper):
                return results, EXIT_DISCONNECT
    return results, exit_code(results, stopper.reason, lost_link)


def exit_code(results: list[EpisodeResult], stop_reason: str | None, lost_link: bool) -> int:
    """The code of a recording that ran to its end (see the module doc): 0 only when every
    episode is complete; a stop signal wins, then a lost link, then any other early end."""
    if stop_reason is not None:
        return 128 + int(getattr(signal, stop_reason, signal.SIGINT))
    if lost_link:
        return EXIT_DISCONNECT
    if not all(r.entry.get("complete") for r in results):
        return EXIT_ERROR
    return EXIT_OK


def parse_config(argv: list[str] | None = None) -> CollectConfig:
    """argv -> the validated config, once; a usage error exits 2 before anything is opened or written."""
    parser = build_parser()
    try:
        return CollectConfig.from_namespace(parser.parse_args(argv))
    except UsageError as e:
        parser.error(str(e))


def check_sim_config(cfg: CollectConfig, parser: argparse.ArgumentParser) -> None:
    """``--sim-config`` must load as the emulator's config (for the robot recorded), before
    anything is opened or written; a bad file is a usage error (exit 2) naming the key."""
    if cfg.sim_config is None:
        return
    from psg.sim.fit.config import PlantConfigError, check_loads

    try:
        check_loads(cfg.sim_config, cfg.robot or DEFAULT_ROBOT)
    except PlantConfigError as e:
        parser.error(f"--sim-config {e}")


def main(argv: list[str] | None = None) -> int:
    cfg = parse_config(argv)
    check_sim_config(cfg, build_parser())
    stopper = Stopper()
    _install_signals(stopper)
    rig = None
    results: list[EpisodeResult] = []
    code = EXIT_ERROR
    error = None
    try:
        rig = VirtualRig(cfg) if cfg.virtual_time else Rig(cfg)  # the port first: a missing or busy port writes nothing
        cal = calibration_hash(rig.io, cfg.calibration, rig.robot.n_channels)
        quality = QualitySpec(duty_channels=rig.robot.n_channels, sources=tuple(rig.sources), device_time=True)
        with (
            DatasetWriter(
                cfg.out, layout=rig.robot.layout, fps=cfg.rate, quality=quality, calibration_hash=cal, resume=cfg.resume
            ) as writer,
            LiveDisplay(enabled=not cfg.quiet) as display,
        ):
            results, code = record(cfg, rig, writer, stopper, display, results)
    except PortError as e:
        error, code = str(e), EXIT_PORT
    except PressureNotSettledError as e:
        error, code = str(e), EXIT_ERROR
    except RecordingCutError as e:
        error, code = str(e), EXIT_DISCONNECT
    except TareError as e:
        error, code = f"tare: {e}", EXIT_ERROR
    except DeviceVentedDuringTare as e:
        error, code = str(e), EXIT_DEVICE_VENT
    except DatasetError as e:
        error, code = str(e), EXIT_DATASET
    except ValueError as e:
        error, code = str(e), EXIT_USAGE
    except Exception as e:  # noqa: BLE001  (exit code 1 with a message, never a bare traceback exit)
        error, code = f"unexpected {type(e).__name__}: {e}", EXIT_ERROR
    finally:
        if rig is not None:
            rig.close()
    if error:
        print(f"psg-collect: error: {error}", file=sys.stderr)
    if cfg.quiet:
        print(
            json.dumps(
                {"exit_code": code, "out": str(cfg.out), "error": error, "episodes": [r.summary() for r in results]}
            )
        )
    elif results:
        for r in results:
            s = r.summary()
            print(
                f"episode {s['episode_index']} {s['scenario']}: {s['sample_count']} samples, {s['end_reason']}"
                f"{'' if s['complete'] else ' (incomplete)'}, vent {s['vented']}, drops {s['drops']}, overruns {s['overruns']}, CRC errors {s['crc_errors']}"
            )
    return code


if __name__ == "__main__":
    sys.exit(main())
