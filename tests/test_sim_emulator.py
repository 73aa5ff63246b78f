"""The emulator in a separate process (``python -m psg.sim``), the host over
the real pty: raw protocol with pyserial (frames built with the independent
``cobs``/``crc`` packages) and the host Sampler; every PSoC-stream fault mode
end to end; determinism under a seed."""

from __future__ import annotations

import json
import os
import select
import signal
import struct
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import pytest
import serial
from cobs import cobs

from _protocol_util import CRC, oracle_frame

GET_INFO, START, STOP, SET_DUTY, HEARTBEAT = 0x01, 0x02, 0x03, 0x04, 0x05
INFO, SAMPLE, ACK, NACK, FAULT = 0x81, 0x82, 0x83, 0x84, 0x85


def parse(wire: bytes) -> list[tuple[int, int, bytes]]:
    """(type, seq, payload) of every valid frame."""
    out = []
    for chunk in wire.split(b"\x00"):
        if not chunk:
            continue
        try:
            raw = cobs.decode(chunk)
        except cobs.DecodeError:
            continue
        if len(raw) >= 10 and CRC.checksum(raw[:-2]) == struct.unpack("<H", raw[-2:])[0]:
            out.append((raw[1], struct.unpack_from("<H", raw, 2)[0], raw[8:-2]))
    return out


@contextmanager
def sim(*args: str) -> Iterator[dict[str, Any]]:
    """Start ``python -m psg.sim`` and yield its endpoints; SIGINT on exit, which must end it."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "psg.sim", *args],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 30)
        assert ready, "psg.sim printed nothing within 30 s"
        line = proc.stdout.readline()
        assert line, "psg.sim exited before printing its endpoints"
        endpoints = json.loads(line)
        human = proc.stdout.readline()
        assert "psg.sim" in human
        endpoints["_proc"] = proc
        yield endpoints
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            _, err = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
    assert proc.returncode == 0, err


def read_for(port: serial.Serial, seconds: float) -> bytes:
    """Everything the device sends in a window of ``seconds`` (for rates and timeouts)."""
    deadline = time.monotonic() + seconds
    out = bytearray()
    while time.monotonic() < deadline:
        out += port.read(4096)
    return bytes(out)


def read_until(
    port: serial.Serial, done: Callable[[list[tuple[int, int, bytes]]], bool], timeout: float = 10.0
) -> list[tuple[int, int, bytes]]:
    """The valid frames read until ``done(frames)`` holds; fails after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    wire = bytearray()
    while not done(frames := parse(bytes(wire[: wire.rfind(0) + 1]))):  # complete frames only
        assert time.monotonic() < deadline, f"expected frames not seen within {timeout} s: {frames}"
        wire += port.read(4096)
    return frames


def test_endpoints_and_raw_protocol_over_the_pty() -> None:
    with sim("--seed", "1") as ep:
        for key in ("psoc", "rdt", "socketcand", "can_base_id", "natnet"):
            assert key in ep, ep
        assert ep["psoc"].startswith("/dev/pts/")
        assert all(ep[k].startswith("127.0.0.1:") for k in ("rdt", "socketcand", "natnet"))
        with serial.Serial(ep["psoc"], timeout=0.05) as port:
            port.write(
                oracle_frame(GET_INFO, 0) + oracle_frame(0x42, 1) + oracle_frame(START, 2, payload=struct.pack("<H", 0))
            )
            frames = read_until(port, lambda f: len(f) >= 3)
            types = [f[0] for f in frames]
            assert types == [INFO, NACK, NACK], frames
            info = frames[0][2]
            assert len(info) == 24 and info[3] == 1 and info[4] == 12 and info[6] == 3
            assert frames[1][2] == struct.pack("<HBB", 1, 0x42, 1)  # UNKNOWN_TYPE
            assert frames[2][2] == struct.pack("<HBB", 2, START, 3)  # BAD_ARGUMENT
            port.write(oracle_frame(START, 3, payload=struct.pack("<H", 100)))
            frames = parse(read_for(port, 0.4))
            assert frames[0][0] == ACK
            samples = [f for f in frames if f[0] == SAMPLE]
            assert 25 <= len(samples) <= 50, len(samples)
            n, flags, supply = struct.unpack_from("<BBH", samples[0][2])
            assert n == 3 and 1900 < supply < 2200
            # 0.4 s without a host frame: the watchdog vents and reports once.
            frames = parse(read_for(port, 0.4))
            assert [f for f in frames if f[0] == FAULT][0][2][:2] == bytes([1, 0xFF])
            port.write(oracle_frame(STOP, 4))


def sampler_run(port: str, seconds: float, duty: float = 0.6) -> tuple[dict[str, Any], dict[str, Any]]:
    from psg._psg_io import Sampler

    rows: list[Any] = []
    with Sampler(port, rate_hz=20.0) as s:
        s.set_duty([duty] * 3)
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            rows.append(s.read(timeout=0.2))
        stats = s.stats()
        cols = s.columns
    import numpy as np

    values = np.concatenate([b["values"] for b in rows if len(b["tick"])])
    flags = np.concatenate([b["flags"] for b in rows if len(b["tick"])])
    return {"values": values, "flags": flags, "columns": cols}, stats


def test_sampler_over_the_pty_sees_the_rig_respond() -> None:
    with sim("--seed", "2") as ep:
        data, stats = sampler_run(ep["psoc"], 2.0)
    p0 = data["columns"].index("psoc.pressure0_kpa")
    pressure = data["values"][:, p0]
    assert pressure[0] < 20 and 120 < pressure[-5:].mean() < 170, pressure
    assert stats["crc_errors"] == 0 and stats["malformed"] == 0 and stats["seq_gaps"] == 0, stats


@pytest.mark.parametrize(
    "fault,check",
    [
        ({"corrupt_rate": 0.002}, lambda s: s["crc_errors"] + s["malformed"] > 0),
        ({"drop_rate": 0.002}, lambda s: s["malformed"] + s["crc_errors"] > 0 and s["seq_gaps"] > 0),
        ({"stall_at_s": 1.5, "stall_s": 0.8}, lambda s: s["seq_gaps"] >= 1),  # after start's 1 s settle
    ],
)
def test_stream_faults_are_counted_by_the_host(fault: dict[str, Any], check: Any) -> None:
    with sim("--seed", "3", "--faults", json.dumps(fault)) as ep:
        data, stats = sampler_run(ep["psoc"], 2.0)
    assert len(data["values"]) >= 30, "the sampler kept ticking through the fault"
    assert check(stats), stats


def test_stall_flags_rows_stale() -> None:
    # fault times count from START; start() first waits 1 s for still vented pressure
    with sim("--seed", "4", "--faults", json.dumps({"stall_at_s": 1.5, "stall_s": 1.0})) as ep:
        data, stats = sampler_run(ep["psoc"], 2.0)
    stale = (data["flags"] & 1) != 0
    assert stale.sum() >= 5, "rows during the stall are flagged stale"
    assert not stale[-3:].any(), "fresh again after the stall"


def test_disconnect_and_reappear_behind_the_symlink(tmp_path: Any) -> None:
    link = str(tmp_path / "ttyPSG")
    faults = {"disconnect_at_s": 1.5, "reconnect_after_s": 0.5}  # after start's 1 s settle
    with sim("--seed", "5", "--link", link, "--faults", json.dumps(faults)) as ep:
        first = os.path.realpath(link)
        assert first == ep["psoc"]
        data, stats = sampler_run(link, 3.0)
        assert os.path.exists(os.path.realpath(link)), "a pty is behind the path again"
    from psg._psg_io import ROW_FLAGS

    disconnected = (data["flags"] & ROW_FLAGS["DISCONNECTED"]) != 0
    assert disconnected.any(), "rows during the unplug are flagged disconnected"
    assert not disconnected[-3:].any(), "the host reconnected"
    link_stats = stats.get("link") or stats
    assert any(v >= 1 for k, v in link_stats.items() if "disconnect" in k and isinstance(v, int)), stats


def test_sensor_saturation_trips_overpressure() -> None:
    faults = {"saturate_at_s": 0.3, "saturate_s": 0.5, "saturate_sensor": "pressure", "saturate_channel": 1}
    with sim("--seed", "6", "--faults", json.dumps(faults)) as ep:
        with serial.Serial(ep["psoc"], timeout=0.05) as port:
            port.write(oracle_frame(START, 0, payload=struct.pack("<H", 50)))
            wire = b""
            for k in range(10):
                port.write(oracle_frame(HEARTBEAT, 1 + k))
                wire += read_for(port, 0.1)
    frames = parse(wire)
    faults_seen = [f[2] for f in frames if f[0] == FAULT]
    assert faults_seen and faults_seen[0][:2] == bytes([2, 1]), frames  # OVERPRESSURE on channel 1
    counts = struct.unpack_from("<H", faults_seen[0], 2)[0]
    assert counts > 3944
    samples = [struct.unpack_from("<BB", f[2]) for f in frames if f[0] == SAMPLE]
    assert any(flags & 8 for _, flags in samples), "samples carry the overpressure flag"


def rest_flex_counts(seed: int, n: int = 20) -> list[float]:
    """Mean flex counts per channel over the first `n` samples at rest."""
    with sim("--seed", str(seed)) as ep:
        with serial.Serial(ep["psoc"], timeout=0.05) as port:
            port.write(oracle_frame(START, 0, payload=struct.pack("<H", 100)))
            frames = read_until(port, lambda f: sum(t == SAMPLE for t, _, _ in f) >= n)
    samples = [f[2] for f in frames if f[0] == SAMPLE][:n]
    assert len(samples) == n
    flex = [struct.unpack_from("<3H", s, 4 + 6) for s in samples]
    return [sum(f[c] for f in flex) / n for c in range(3)]


def test_same_seed_same_rig_across_processes() -> None:
    # In real time the host's commands land on whichever plant millisecond they
    # reach, so exact replay is a virtual-time property (test_sim_virtual.py).
    # Across processes the seed still fixes the rig: each flex unit's flat
    # resistance (±30 % spread) reads the same to within the ADC noise.
    a, b, c = rest_flex_counts(11), rest_flex_counts(11), rest_flex_counts(12)
    assert max(abs(x - y) for x, y in zip(a, b)) < 3, (a, b)
    assert max(abs(x - y) for x, y in zip(a, c)) > 10, (a, c)


def test_single_finger_robot_reports_one_channel() -> None:
    with sim("--robot", "psf") as ep:
        assert ep["n_channels"] == 1 and ep["robot"] == "psf"
        with serial.Serial(ep["psoc"], timeout=0.05) as port:
            port.write(oracle_frame(GET_INFO, 0) + oracle_frame(START, 1, payload=struct.pack("<H", 100)))
            frames = read_until(port, lambda f: any(t == SAMPLE for t, _, _ in f))
    assert frames[0][0] == INFO and frames[0][2][6] == 1
    sample = next(f[2] for f in frames if f[0] == SAMPLE)
    assert len(sample) == 4 + 8 and sample[0] == 1


def test_bad_config_is_refused_with_the_key() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "psg.sim", "--faults", '{"drop_rate": 3}'], capture_output=True, text=True, timeout=30
    )
    assert proc.returncode == 2 and "faults.drop_rate" in proc.stderr


def test_a_stall_of_the_emulator_process_does_not_trip_the_watchdog() -> None:
    # A loaded host can deschedule the emulator's process; the host's heartbeats pile up in
    # the pty meanwhile. A real board took them in as they came: so must the emulator, or
    # its watchdog (0.5 s) vents a board whose host never went quiet.
    from psg._psg_io import Sampler

    with sim("--seed", "7") as ep:
        proc = ep["_proc"]
        with Sampler(ep["psoc"], rate_hz=20.0) as s:
            s.set_duty([0.3] * 3)
            assert len(s.read(timeout=1.0)["tick"]) > 0
            os.kill(proc.pid, signal.SIGSTOP)
            try:
                time.sleep(0.8)  # the stall's length, not a wait for anything
            finally:
                os.kill(proc.pid, signal.SIGCONT)
            seen = 0
            while seen < 20:  # rows from after the stall: the board's output since caught up
                seen += len(s.read(timeout=1.0)["tick"])
            stats = s.stats()
    assert stats["vent_latched"] is None and stats["device_vents"] == 0, stats
    assert stats["faults"]["watchdog"] == 0, stats["faults"]
