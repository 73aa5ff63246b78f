"""``python -m psg.sim``: run the emulated rig in real time (``python -m psg.sim fit`` is :mod:`psg.sim.fit`).

The PSoC link is a pseudo-terminal (open it as you would ``/dev/ttyACM0``),
optionally also ``socket://127.0.0.1:PORT``; the load cell answers ATI RDT on
UDP and the Net F/T CAN layout on a socketcand TCP server; the mocap answers
NatNet 4.1 unicast. Everything binds 127.0.0.1 only.

The first line of stdout is one JSON object naming the endpoints::

    {"psoc": "/dev/pts/7", "rdt": "127.0.0.1:41234", "socketcand": "127.0.0.1:40321",
     "can_base_id": 256, "natnet": "127.0.0.1:51510", ...,
     "collect_args": ["--port", "/dev/pts/7", "--loadcell", "rdt://127.0.0.1:41234",
                      "--mocap", "natnet://127.0.0.1:51510"]}

(``collect_args``: the psg-collect arguments that record from it, ready to paste), then one
human-readable line. It runs until SIGINT or SIGTERM. While it runs,
lines on stdin change the scenario: ``behaviour tip`` / ``behaviour free``.

:func:`run_virtual` is the same rig in virtual time, read to the end (benchmarks, tests).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
from typing import Any

from psg._native import NativeModuleMissing, needs_native


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m psg.sim", description=__doc__.split("\n\n")[0])
    p.add_argument("--config", help="TOML config (firmware_sim/config/psg.toml documents every key)")
    p.add_argument("--seed", type=int, default=0, help="seed of every noise and fault stream")
    p.add_argument("--behaviour", choices=["free", "tip"], default="free", help="Free Bending or Tip Contact")
    p.add_argument("--robot", choices=["psg", "psf"], default="psg", help="3-finger gripper or single finger")
    p.add_argument("--tcp-port", type=int, help="also serve the PSoC link on 127.0.0.1:PORT (0 = free port)")
    p.add_argument("--link", help="stable symlink to the current pty (survives a disconnect fault)")
    p.add_argument("--faults", default="{}", help="JSON object of [faults] keys, e.g. '{\"drop_rate\": 0.01}'")
    p.add_argument(
        "--standard-ports",
        action="store_true",
        help="use the instruments' own ports (RDT 49152, socketcand 29536, NatNet 1510) instead of free ones",
    )
    p.add_argument("--print-config", action="store_true", help="print the default config file and exit")
    return p.parse_args(argv)


def run_virtual(duties: Any, *, loadcell: bool = False, mocap: bool = False, **kw: Any) -> dict[str, Any]:
    """Every row of a virtual-time run through the full byte path, as arrays: ``columns``,
    ``values`` (n, k), ``tick``, ``host_time_s``, ``device_time_us``, ``flags``, and the
    sampler's ``overruns``. A thin reader over ``psg._psg_io.virtual_sampler`` (the one
    virtual-time entry point; ``kw`` are its arguments: row ``i`` of ``duties`` is in effect
    from tick ``i * hold_ticks``); the load cell and mocap are off unless asked for."""
    import numpy as np

    from psg._psg_io import virtual_sampler

    sampler = virtual_sampler(duties, loadcell=loadcell, mocap=mocap, **kw)
    parts = []
    with sampler:
        while sampler.running:
            parts.append(sampler.read(timeout=1.0))
    parts.append(sampler.read(timeout=0.0))
    parts = [p for p in parts if len(p["tick"])]
    k = len(sampler.columns)
    out: dict[str, Any] = {"columns": list(sampler.columns)}
    for key in ("tick", "host_time_s", "device_time_us", "flags"):
        out[key] = np.concatenate([p[key] for p in parts]) if parts else np.empty(0)
    out["values"] = np.concatenate([p["values"].reshape(-1, k) for p in parts]) if parts else np.empty((0, k))
    out["overruns"] = sampler.stats()["overruns"]
    return out


def collect_args(endpoints: dict[str, Any]) -> list[str]:
    """The psg-collect flags that record from this emulator (its sources need their URL schemes)."""
    return [
        "--port",
        str(endpoints["psoc"]),
        "--loadcell",
        f"rdt://{endpoints['rdt']}",
        "--mocap",
        f"natnet://{endpoints['natnet']}",
    ]


def _watch_stdin(emulator: Any, stop: threading.Event) -> None:
    """Scenario commands on stdin; EOF just stops listening (the rig keeps running)."""
    for line in sys.stdin:
        words = line.split()
        if len(words) == 2 and words[0] == "behaviour":
            try:
                emulator.set_behaviour(words[1])
                print(json.dumps({"behaviour": words[1]}), flush=True)
            except ValueError as e:
                print(json.dumps({"error": str(e)}), flush=True)
        if stop.is_set():
            return


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        with needs_native("the emulator (python -m psg.sim)"):
            from psg._psg_io import ConfigError, Emulator, default_config_toml
    except NativeModuleMissing as e:
        print(f"psg.sim: {e}", file=sys.stderr)
        return 2

    if args.print_config:
        sys.stdout.write(default_config_toml())
        return 0
    try:
        faults = json.loads(args.faults)
        if not isinstance(faults, dict):
            raise ValueError("--faults must be a JSON object")
        emulator = Emulator(
            args.config,
            seed=args.seed,
            robot=args.robot,
            behaviour=args.behaviour,
            faults=faults,
            tcp_port=args.tcp_port,
            symlink=args.link,
            standard_ports=args.standard_ports,
        )
        emulator.start()
    except (ConfigError, ValueError, OSError) as e:
        print(f"psg.sim: {e}", file=sys.stderr)
        return 2
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    endpoints = dict(emulator.endpoints(), seed=args.seed, behaviour=args.behaviour, pid=os.getpid())
    endpoints["collect_args"] = collect_args(endpoints)
    print(json.dumps(endpoints), flush=True)
    print(
        f"psg.sim: {args.robot} rig ({args.behaviour}) on {endpoints['psoc']}; load cell rdt {endpoints['rdt']}, "
        f"socketcand {endpoints['socketcand']} (id {endpoints['can_base_id']:#x}); mocap natnet {endpoints['natnet']}. "
        f"Record from it with: psg-collect {' '.join(endpoints['collect_args'])} --scenario osc-free --duration 60 "
        "--out data/sim. Ctrl-C stops.",
        flush=True,
    )
    threading.Thread(target=_watch_stdin, args=(emulator, stop), daemon=True).start()
    while not stop.wait(0.5):
        pass
    emulator.stop()
    return 0
