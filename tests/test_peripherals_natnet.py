"""NatNet 4.1 unicast against the emulated Motive (its own Rust thread): a
plain Python UDP client does CONNECT → SERVERINFO, MODELDEF and reads frames;
the Rust decoder parses them, ``struct`` cross-checks the header fields."""

from __future__ import annotations

import socket
import struct
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from psg._psg_io import PeripheralSim, ProtocolError, natnet_connect, natnet_decode, natnet_request

SERVERINFO, MODELDEF, FRAMEOFDATA, KEEPALIVE, REQUEST_MODELDEF, DISCONNECT = 1, 5, 7, 10, 4, 9


def _markers() -> list[tuple[float, float, float]]:
    return [(10.0 * k, -2.0 * k, 50.0 + k) for k in range(30)]


def test_handshake_modeldef_and_frames_with_occlusion() -> None:
    visible = [True] * 30
    visible[12] = False  # finger 2, marker 3
    with PeripheralSim() as sim, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sim.set_state(t_s=0.5, markers_mm=_markers(), marker_visible=visible)
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(5.0)
        server = tuple(sim.endpoints["natnet"].split(":"))
        server = (server[0], int(server[1]))
        sock.sendto(natnet_connect(), server)
        data, _ = sock.recvfrom(65536)
        msg_id, size = struct.unpack_from("<HH", data)
        assert (msg_id, size) == (SERVERINFO, len(data) - 4)
        info = natnet_decode(data)
        assert info["natnet_version"] == [4, 1, 0, 0]
        assert info["multicast"] is False

        sock.sendto(natnet_request(REQUEST_MODELDEF), server)
        got_def, frames = None, []
        deadline = time.monotonic() + 5.0
        while (got_def is None or len(frames) < 3) and time.monotonic() < deadline:
            data, _ = sock.recvfrom(65536)
            decoded = natnet_decode(data)
            if decoded["message_id"] == MODELDEF:
                got_def = decoded
            elif decoded["message_id"] == FRAMEOFDATA:
                assert struct.unpack_from("<I", data, 4)[0] == decoded["frame_number"]
                frames.append(decoded)
            sock.sendto(natnet_request(KEEPALIVE), server)
        assert got_def is not None and len(frames) >= 3
        assert list(got_def["marker_sets"]) == ["finger1", "finger2", "finger3"]
        assert got_def["marker_sets"]["finger2"][2] == "finger2_3"

        frame = frames[-1]
        assert [f["frame_number"] for f in frames] == sorted(f["frame_number"] for f in frames)
        labeled = frame["labeled_markers_mm"]
        assert len(labeled) == 30
        for k, (model, marker, pos, occluded) in enumerate(labeled):
            assert (model, marker) == (k // 10 + 1, k % 10 + 1)
            assert occluded == (k == 12)
            if not occluded:
                assert pos == pytest.approx(_markers()[k], abs=1e-3)
        assert frame["marker_sets_mm"]["finger1"][1] == pytest.approx(_markers()[1], abs=1e-3)
        assert frame["timestamp"] == pytest.approx(0.5)
        assert sim.stats()["natnet_connects"] == 1
        sock.sendto(natnet_request(DISCONNECT), server)


def test_truncated_frames_raise_protocol_error() -> None:
    with PeripheralSim() as sim, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sim.set_state(t_s=0.1, markers_mm=_markers())
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(5.0)
        host, port = sim.endpoints["natnet"].split(":")
        sock.sendto(natnet_connect(), (host, int(port)))
        while True:
            data, _ = sock.recvfrom(65536)
            if struct.unpack_from("<H", data)[0] == FRAMEOFDATA:
                break
    with pytest.raises(ProtocolError, match="payload"):
        natnet_decode(data[:-1])  # header's payload size no longer fits
    payload = data[4:-6]
    with pytest.raises(ProtocolError, match="truncated"):
        natnet_decode(struct.pack("<HH", FRAMEOFDATA, len(payload)) + payload)


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=300))
def test_arbitrary_bytes_decode_or_raise_protocol_error(data: bytes) -> None:
    try:
        natnet_decode(data)
    except ProtocolError:
        pass
