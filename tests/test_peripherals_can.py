"""python-can's stock ``socketcand`` client reads the emulated load cell over a
real TCP connection; the Rust decoder turns the Net F/T CAN frames into forces.
The servers run in their own (Rust) threads, the client in the test's."""

from __future__ import annotations

import struct

import can
import pytest

from psg._psg_io import DeviceTimeout, NetFtCanDecoder, PeripheralSim, ProtocolError
from psg.peripherals import CanLoadCell, CanLoadCellConfig


@pytest.fixture
def sim():
    with PeripheralSim() as s:
        yield s


def _config(sim: PeripheralSim, **kw) -> CanLoadCellConfig:
    host, port = sim.endpoints["socketcand"].split(":")
    return CanLoadCellConfig(host=host, port=int(port), base_id=sim.endpoints["can_base_id"], **kw)


def test_python_can_socketcand_reads_forces_and_bias(sim: PeripheralSim) -> None:
    sim.set_state(t_s=2.5, force_n=(3.0, -6.5, 25.0), torque_nm=(0.1, -0.25, 0.002))
    with CanLoadCell(_config(sim)) as cell:
        assert isinstance(cell.bus, can.interfaces.socketcand.SocketCanDaemonBus)
        first = cell.read()
        assert first.wrench == pytest.approx((3.0, -6.5, 25.0, 0.1, -0.25, 0.002), abs=1e-9)
        assert first.timestamp == pytest.approx(2.5)
        assert (first.status, first.overload) == (0, False)
        second = cell.read()
        assert second.sample == (first.sample + 1) % 65536

        cell.bias()
        assert cell.read().wrench == pytest.approx((0.0,) * 6)
        sim.set_state(t_s=2.6, force_n=(3.0, -6.5, 35.0), torque_nm=(0.1, -0.25, 0.002), overload=True)
        loaded = cell.read()
        assert loaded.wrench[2] == pytest.approx(10.0)
        assert loaded.overload
        assert (cell.stats.samples, cell.stats.malformed, cell.stats.gaps) == (4, 0, 0)
    assert sim.stats()["can_samples"] == 4
    assert sim.stats()["can_biases"] == 1


def test_wrong_base_id_times_out_with_a_typed_error(sim: PeripheralSim) -> None:
    with CanLoadCell(_config(sim)) as good:  # the right id answers
        good.read()
    cfg = _config(sim)
    wrong = CanLoadCellConfig(host=cfg.host, port=cfg.port, base_id=cfg.base_id + 0x10, timeout_s=0.2)
    with CanLoadCell(wrong) as cell:
        with pytest.raises(DeviceTimeout):
            cell.read()
        assert cell.stats.timeouts == 1


def test_decoder_rejects_bad_frames_and_counts_them() -> None:
    dec = NetFtCanDecoder(0x100)
    # base+6 without base+5 first, then a short base+5.
    with pytest.raises(ProtocolError):
        dec.feed(0x106, bytes(8))
    with pytest.raises(ProtocolError):
        dec.feed(0x105, bytes(7))
    assert dec.malformed == 2
    # A good pair, built with struct straight from the layout (Fx Tx Fy Ty | Fz Tz status sample#).
    assert dec.feed(0x105, struct.pack("<4h", 320, -1000, 64, 2000)) is None
    got = dec.feed(0x106, struct.pack("<hhHH", -32, 500, 0, 9))
    assert got is not None
    assert got["wrench"] == pytest.approx([10.0, 2.0, -1.0, -1.0, 2.0, 0.5])
    assert got["sample"] == 9
    assert dec.feed(0x200, b"\x01") is None  # another device's frame
    assert dec.request() == (0x100, b"\x02")
    assert dec.bias_request() == (0x100, b"\x04")
