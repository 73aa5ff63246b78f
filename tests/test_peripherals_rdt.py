"""A Python RDT client over real UDP against the emulated Axia80 (its own
Rust thread), checked against ``struct`` straight from the ATI layout."""

from __future__ import annotations

import socket
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from psg._psg_io import PeripheralSim, ProtocolError, rdt_decode, rdt_request

RECORD = ">III6i"  # rdt_sequence, ft_sequence, status, Fx Fy Fz Tx Ty Tz counts


def _addr(endpoint: str) -> tuple[str, int]:
    host, port = endpoint.split(":")
    return host, int(port)


def _recv_record(sock: socket.socket) -> bytes:
    data, _ = sock.recvfrom(2048)
    return data


def test_python_client_streams_records_and_biases() -> None:
    with PeripheralSim(rdt_rate_hz=200.0) as sim, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sim.set_state(t_s=1.0, force_n=(4.0, -1.5, 20.0), torque_nm=(0.01, 0.0, -0.2), overload=True)
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(5.0)
        server = _addr(sim.endpoints["rdt"])
        request = struct.pack(">HHI", 0x1234, 0x0002, 0)
        assert rdt_request("realtime") == request
        sock.sendto(request, server)

        first = _recv_record(sock)
        seq, ft_seq, status, *counts = struct.unpack(RECORD, first)
        assert seq == 1, "rdt_sequence restarts at 1 for each request"
        assert status & (1 << 30), "bit 30: sensing range exceeded"
        assert counts == [4_000_000, -1_500_000, 20_000_000, 10_000, 0, -200_000]
        (rec,) = rdt_decode(first)
        assert rec["wrench"] == pytest.approx([4.0, -1.5, 20.0, 0.01, 0.0, -0.2])
        assert (rec["rdt_sequence"], rec["ft_sequence"], rec["overload"]) == (seq, ft_seq, True)

        second = rdt_decode(_recv_record(sock))[0]
        assert second["rdt_sequence"] == 2

        sock.sendto(rdt_request("bias"), server)
        # Records already in flight may predate the bias: read until one is zero.
        for _ in range(200):
            rec = rdt_decode(_recv_record(sock))[0]
            if rec["counts"] == [0] * 6:
                break
        assert rec["counts"] == [0] * 6

        assert sim.stats()["rdt_bad_requests"] == 0
        sock.sendto(rdt_request("stop"), server)


def test_malformed_record_packets_raise_protocol_error() -> None:
    good = struct.pack(RECORD, 1, 2, 0, 1, 2, 3, 4, 5, 6)
    with pytest.raises(ProtocolError, match="36-byte"):
        rdt_decode(good[:-1])
    with pytest.raises(ProtocolError):
        rdt_decode(good + b"\x00")
    assert len(rdt_decode(good * 3)) == 3  # buffered mode
    with pytest.raises(ProtocolError):
        rdt_request("fly")


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=200))
def test_arbitrary_bytes_decode_or_raise_protocol_error(data: bytes) -> None:
    try:
        records = rdt_decode(data)
    except ProtocolError:
        assert len(data) % 36 != 0 or not data
    else:
        assert len(records) * 36 == len(data)
