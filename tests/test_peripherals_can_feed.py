"""The Net F/T CAN load cell fused into a running sampler: python-can's stock socketcand
client reads the emulated box over real TCP, a CanLoadCellFeeder thread pushes each wrench
into an ExternalFeed, and the Rust sampler fuses it with the PSoC (a real pty) at its
ticks. Plus the ``can:`` URL forms psg-collect accepts. Every wait is on sampler rows."""

from __future__ import annotations

import numpy as np
import pytest

from psg._psg_io import ROW_FLAGS, ConfigError, DeviceDisconnected, Emulator, ExternalFeed, Sampler
from psg.peripherals import LOADCELL_CHANNELS, CanLoadCellConfig, CanLoadCellFeeder

DISCONNECTED = ROW_FLAGS["DISCONNECTED"]
LOADCELL_STALE = 1 << (ROW_FLAGS["STALE_SOURCE_BASE"] + 1)  # source 1 (after the PSoC) is stale or missing


def _read_until(sampler: Sampler, cond, rows: int = 100) -> dict[str, np.ndarray]:
    """Rows (read in Rust, GIL released) until ``cond(row values, row flags)`` holds for one."""
    parts = []
    for _ in range(rows):
        b = sampler.read(2.0)
        assert len(b["tick"]), "the sampler stopped producing rows"
        parts.append(b)
        if any(cond(v, int(f)) for v, f in zip(b["values"], b["flags"])):
            return {k: np.concatenate([p[k] for p in parts]) for k in ("values", "flags", "ages_ms")}
    raise AssertionError("condition never met")


@pytest.fixture
def emulator():
    with Emulator(seed=1, robot="psg", behaviour="tip") as emu:
        yield emu.endpoints()


def test_can_readings_are_fused_fresh_then_flagged_when_the_reader_stops(emulator) -> None:
    host, port = emulator["socketcand"].split(":")
    config = CanLoadCellConfig(host=host, port=int(port), channel=emulator["can_bus"], base_id=emulator["can_base_id"])
    feed = ExternalFeed("loadcell", list(LOADCELL_CHANNELS))
    feeder = CanLoadCellFeeder(config, feed, rate_hz=100.0)
    feeder.start()
    with Sampler(emulator["psoc"], rate_hz=20.0, loadcell=feed) as sampler:
        cols = list(sampler.columns)
        fx = cols.index("loadcell.fx_n")
        assert cols[fx : fx + 6] == [f"loadcell.{c}" for c in LOADCELL_CHANNELS]
        fresh = _read_until(sampler, lambda v, f: np.isfinite(v[fx : fx + 6]).all() and not f & LOADCELL_STALE)
        last = -1
        assert fresh["ages_ms"][last, 1] < 500.0  # requested at 100 Hz: recent (loose bound: a loaded machine)
        feeder.stop()  # the reader ends: its feed closes
        gone = _read_until(sampler, lambda v, f: bool(f & DISCONNECTED and f & LOADCELL_STALE))
    stats = sampler.stats()  # after stop(): the last tick's counters are published
    assert gone["flags"][last] & LOADCELL_STALE
    assert stats["sources"]["loadcell"]["packets"] == feeder.stats.pushed > 0
    assert stats["sources"]["loadcell"]["disconnects"] == 1
    with pytest.raises(DeviceDisconnected):
        feed.push([0.0] * 6)  # closed


def test_a_feed_refuses_bad_pushes_and_bad_sources() -> None:
    feed = ExternalFeed("loadcell", ["fx_n", "fy_n"])
    with pytest.raises(ConfigError, match="2 channels"):
        feed.push([1.0])
    with pytest.raises(ConfigError, match="infinite"):
        feed.push([float("inf"), 0.0])
    assert feed.stats()["packets"] == 0
    with pytest.raises(ConfigError):
        ExternalFeed("load cell", ["fx_n"])
    with pytest.raises(ConfigError, match="ExternalFeed"):
        Sampler("/dev/null-no-such-port", loadcell=3)  # refused before the port is opened


@pytest.mark.parametrize(
    ("url", "kw", "expect"),
    [
        (
            "can:socketcand:can0@127.0.0.1:4000",
            {},
            dict(interface="socketcand", channel="can0", host="127.0.0.1", port=4000),
        ),
        ("can:socketcand:vcan1@localhost", {}, dict(host="localhost", port=29536, channel="vcan1")),
        (
            "can:socketcand:can0?base_id=0x200&cpf=64&cpt=500&rate=25",
            {"endpoint": "127.0.0.1:5"},
            dict(port=5, base_id=0x200, counts_per_force=64.0, counts_per_torque=500.0, request_rate_hz=25.0),
        ),
        (
            "can:socketcand",
            {"endpoint": "127.0.0.1:7", "channel": "can9", "base_id": 0x10},
            dict(port=7, channel="can9", base_id=0x10),
        ),
        ("can:socketcan:can0", {}, dict(interface="socketcan", channel="can0")),
    ],
)
def test_can_url_forms(url: str, kw: dict, expect: dict) -> None:
    c = CanLoadCellConfig.from_url(url, **kw)
    for k, v in expect.items():
        assert getattr(c, k) == v, (k, getattr(c, k))


@pytest.mark.parametrize(
    ("url", "why"),
    [
        ("rdt://x", "start with 'can:'"),
        ("can:socketcand:can0", "needs the server"),
        ("can:socketcand:can0@127.0.0.1:99999", "HOST[:PORT]"),
        ("can:socketcan:can0@host", "socketcand only"),
        ("can:socketcand:can0@h?cpf=-1", "positive"),
        ("can:socketcand:can0@h?speed=9", "unknown parameter"),
        ("can:socketcand:can0@h?base_id=0x7ff", "11-bit"),
        ("can:socketcan", "no CHANNEL"),
    ],
)
def test_bad_can_urls_say_what_is_wrong(url: str, why: str) -> None:
    with pytest.raises(ValueError, match="bad CAN load-cell URL") as e:
        CanLoadCellConfig.from_url(url)
    assert why in str(e.value)
