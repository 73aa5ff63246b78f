"""The sampler binding against a protocol-v1 device written here in plain Python
(struct + the ``cobs`` and ``crc`` packages, independent of the Rust codec), served on
a real pty exactly as the PSoC's /dev/ttyACM0 would be."""

from __future__ import annotations

import os
import select
import struct
import threading
import time

import numpy as np
import pytest
from cobs import cobs

from _protocol_util import CRC, oracle_frame
from psg import _psg_io as m

GET_INFO, START, STOP, SET_DUTY, HEARTBEAT, VENT = 1, 2, 3, 4, 5, 6
INFO, SAMPLE, ACK = 0x81, 0x82, 0x83


class FakePsoc:
    """Answers GET_INFO/START/STOP/SET_DUTY/VENT and streams SAMPLEs on a pty master."""

    def __init__(self, *, mute: bool = False) -> None:
        self.master, self.slave = os.openpty()
        self.path = os.ttyname(self.slave)
        self.mute = mute
        self.received: list[tuple[int, bytes]] = []
        self._received_more = threading.Condition()  # notified after each frame taken in
        self.duty = [0, 0, 0]
        self.rate = 0
        self.seq = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _send(self, msg_type: int, payload: bytes = b"") -> None:
        t_us = int(time.monotonic() * 1e6) & 0xFFFFFFFF  # the device clock wraps
        os.write(self.master, oracle_frame(msg_type, self.seq & 0xFFFF, t_us, payload))
        self.seq += 1

    def _answer(self, raw: bytes) -> None:
        version, msg_type, seq, _t = struct.unpack_from("<BBHI", raw)
        assert version == 1 and CRC.checksum(raw[:-2]) == struct.unpack("<H", raw[-2:])[0]
        payload = raw[8:-2]
        with self._received_more:
            self.received.append((msg_type, payload))
            self._received_more.notify_all()
        if msg_type == GET_INFO and not self.mute:
            info = struct.pack("<3BBBBBBHHHHHHI", 1, 0, 0, 1, 12, 16, 3, 0, 5000, 2000, 10000, 1000, 500, 3900, 777)
            self._send(INFO, info)
        elif msg_type in (START, STOP, SET_DUTY, VENT):
            if msg_type == START:
                self.rate = struct.unpack("<H", payload)[0]
            elif msg_type == STOP:
                self.rate = 0
            elif msg_type == SET_DUTY:
                self.duty = list(struct.unpack("<3H", payload))
            elif msg_type == VENT:
                self.duty = [0, 0, 0]
            self._send(ACK, struct.pack("<HB", seq, msg_type))

    def _sample(self) -> bytes:
        # ~98 kPa absolute at Vs = 5 V: Vout = 5 (0.002421 P - 0.00842) -> counts of 4095 at 5 V.
        p = round(5 * (0.002421 * 98.0 - 0.00842) / 5 * 4095)
        vented = 1 if self.duty == [0, 0, 0] else 0
        return struct.pack("<BBH3H3H3H3H", 3, vented, 2048, p, p, p, 2048, 2048, 2048, 819, 819, 819, *self.duty)

    def _run(self) -> None:
        pending = b""
        next_sample = time.monotonic()
        while not self._stop.is_set():
            ready, _, _ = select.select([self.master], [], [], 0.002)
            if ready:
                try:
                    pending += os.read(self.master, 4096)
                except OSError:  # the host side closed
                    return
                *chunks, pending = pending.split(b"\x00")
                for chunk in chunks:
                    if chunk:
                        self._answer(cobs.decode(chunk))
            if self.rate and time.monotonic() >= next_sample:
                self._send(SAMPLE, self._sample())
                next_sample += 1.0 / self.rate

    def types(self) -> list[int]:
        return [t for t, _ in self.received]

    def wait_for(self, predicate, timeout: float = 3.0) -> None:
        """Block until ``predicate()`` holds, re-checked each time a frame arrives."""
        with self._received_more:
            assert self._received_more.wait_for(predicate, timeout), "condition not reached in time"

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        os.close(self.master)
        os.close(self.slave)


def wait_until(predicate, step, timeout: float = 3.0) -> None:
    """Run ``step`` (a bounded blocking read of the sampler) until ``predicate()`` holds."""
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "condition not reached in time"
        step()


@pytest.fixture
def psoc():
    device = FakePsoc()
    yield device
    device.close()


def test_exception_hierarchy():
    assert issubclass(m.DeviceTimeout, TimeoutError) and issubclass(m.DeviceTimeout, m.PsgError)
    assert issubclass(m.DeviceDisconnected, ConnectionError)
    assert issubclass(m.SafetyError, ValueError) and issubclass(m.ConfigError, m.PsgError)


def test_a_missing_port_is_a_clear_error_naming_the_path():
    with pytest.raises(m.PsgError, match="/dev/ttyACM-psg-missing") as info:
        m.Sampler("/dev/ttyACM-psg-missing")
    assert isinstance(info.value, m.DeviceDisconnected)
    with pytest.raises(m.ConfigError):
        m.Sampler("carrier-pigeon://coop")


def test_a_silent_device_times_out():
    device = FakePsoc(mute=True)
    try:
        with pytest.raises(TimeoutError, match="GET_INFO"):
            m.Sampler(device.path)
    finally:
        device.close()


def test_bad_settings_are_config_errors(psoc):
    with pytest.raises(m.ConfigError, match="rate_hz"):
        m.Sampler(psoc.path, rate_hz=5000)
    with pytest.raises(m.ConfigError):
        m.Sampler(psoc.path, max_pressure_kpa=float("nan"))
    with pytest.raises(m.ConfigError, match="unsupported source"):
        m.Sampler(psoc.path, loadcell="carrier-pigeon://coop")


def test_rows_shapes_dtypes_and_commands(psoc):
    s = m.Sampler(psoc.path, rate_hz=50)
    assert s.info["serial"] == 777
    assert s.info["max_duty"] == pytest.approx([0.58] * 3)
    assert s.sources == ["psoc"]
    k = len(s.columns)
    assert s.columns[0] == "psoc.pressure0_kpa" and k == 19
    s.start()
    assert s.running
    assert s.info["atmospheric_kpa"] == pytest.approx([98.0] * 3, abs=0.5)
    batch = s.read(timeout=2.0)
    n = len(batch["tick"])
    assert n >= 1
    assert batch["tick"].dtype == np.uint64 and batch["flags"].dtype == np.uint32
    assert batch["host_time_s"].dtype == np.float64 and batch["device_time_us"].shape == (n,)
    assert batch["values"].shape == (n, k) and batch["values"].dtype == np.float64
    assert batch["ages_ms"].shape == (n, 1)
    assert batch["values"].flags["C_CONTIGUOUS"] and batch["values"].flags["WRITEABLE"]
    assert np.all(np.abs(batch["values"][:, 0]) < 2.0), "vented gauge pressure near 0"

    before = len(psoc.received)
    for bad in ([float("nan"), 0, 0], [-0.1, 0, 0], [0, 1.5, 0], [0.1, 0.1]):
        with pytest.raises(m.SafetyError):
            s.set_duty(bad)
    s.read(timeout=0.2)  # a few ticks pass: nothing may have been sent
    assert SET_DUTY not in psoc.types()[before:]

    s.set_duty([0.9, 0.1, 0.0])  # 0.9 is above the 290 kPa limit: clamped to 0.58
    wait_until(lambda: SET_DUTY in psoc.types(), step=lambda: s.read(timeout=0.05))
    assert psoc.duty[0] == int(0.58 * 65535) and psoc.duty[1] == round(0.1 * 65535)
    # With nothing else to send, a heartbeat goes out at least every 100 ms.
    wait_until(lambda: HEARTBEAT in psoc.types(), step=lambda: s.read(timeout=0.05))

    stats = s.stats()
    for key in (
        "p50_ms",
        "p99_ms",
        "max_ms",
        "overruns",
        "dropped_rows",
        "crc_errors",
        "malformed",
        "seq_gaps",
        "faults",
        "sources",
    ):
        assert key in stats
    assert stats["clamped"] == 1 and stats["crc_errors"] == 0
    s.stop()
    assert not s.running
    psoc.wait_for(lambda: psoc.types()[-2:] == [VENT, STOP])
    s.stop()  # idempotent
    t0 = time.monotonic()
    rest = s.read()  # stopped: returns at once with what is left
    assert time.monotonic() - t0 < 1.0
    assert rest["values"].shape[1] == k


def test_context_manager_starts_and_stops(psoc):
    with m.Sampler(psoc.path, rate_hz=20) as s:
        assert s.running
        assert len(s.read(timeout=2.0)["tick"]) >= 1
    assert not s.running
    psoc.wait_for(lambda: psoc.types()[-2:] == [VENT, STOP])


def test_synthetic_sampler_and_empty_reads():
    s = m.Sampler.synthetic(rate_hz=100, channels=3)
    with pytest.raises(m.PsgError, match="start"):
        s.read(timeout=0)
    s.start()
    b = s.read(timeout=1.0)
    assert b["values"].shape[1] == 3
    s.stop()
    empty = s.read(timeout=0)
    assert empty["values"].shape == (0, 3) and empty["ages_ms"].shape == (0, 1)
    with pytest.raises(m.ConfigError):
        s.read(timeout=-1)
    assert s.stats()["overruns"] >= 0 and s.info is None
