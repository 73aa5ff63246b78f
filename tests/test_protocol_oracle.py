"""Protocol v1 against independent oracles: the PyPI ``cobs`` and ``crc`` packages.

Frames made by Rust must decode and verify with them, and frames built with them
(plus ``struct``) must decode in Rust, field for field.
"""

from __future__ import annotations

import struct
from pathlib import Path

import pytest
from cobs import cobs
from hypothesis import given, settings
from hypothesis import strategies as st

from _protocol_util import CRC, oracle_frame
from psg import _psg_io as io

GOLDEN = Path(__file__).resolve().parents[1] / "crates" / "psg_io" / "tests" / "data" / "golden_v1.txt"

TYPES = {
    "GET_INFO": 0x01,
    "START": 0x02,
    "STOP": 0x03,
    "SET_DUTY": 0x04,
    "HEARTBEAT": 0x05,
    "VENT": 0x06,
    "INFO": 0x81,
    "SAMPLE": 0x82,
    "ACK": 0x83,
    "NACK": 0x84,
    "FAULT": 0x85,
}


def oracle_decode(wire: bytes) -> tuple[int, int, int, int, bytes]:
    """(version, type, seq, t_us, payload) of one wire frame, checked with the oracles."""
    assert wire[-1] == 0 and 0 not in wire[:-1], "0x00 must appear only as the delimiter"
    assert len(wire) <= 64, "one USB full-speed packet"
    raw = cobs.decode(wire[:-1])
    body, (crc,) = raw[:-2], struct.unpack("<H", raw[-2:])
    assert CRC.checksum(body) == crc, "CRC-16/IBM-3740 mismatch"
    version, msg_type, seq, t_us = struct.unpack("<BBHI", body[:8])
    return version, msg_type, seq, t_us, body[8:]


u16 = st.integers(0, 0xFFFF)
u32 = st.integers(0, 0xFFFFFFFF)
u8 = st.integers(0, 0xFF)


@st.composite
def messages(draw) -> dict:
    kind = draw(st.sampled_from(sorted(TYPES)))
    m = {"type": kind, "seq": draw(u16), "t_us": draw(u32)}
    if kind == "START":
        m["rate_hz"] = draw(u16)
    elif kind == "SET_DUTY":
        m["duty"] = draw(st.lists(u16, min_size=1, max_size=6))
    elif kind == "INFO":
        m.update(
            fw_version=tuple(draw(st.lists(u8, min_size=3, max_size=3))),
            protocol_version=draw(u8),
            adc_bits=draw(u8),
            pwm_bits=draw(u8),
            n_channels=draw(u8),
            adc_vref_mv=draw(u16),
            supply_divider_milli=draw(u16),
            pwm_high_mv=draw(u16),
            max_rate_hz=draw(u16),
            watchdog_ms=draw(u16),
            overpressure_counts=draw(u16),
            serial=draw(u32),
        )
    elif kind == "SAMPLE":
        n = draw(st.integers(1, 6))
        m.update(
            n_channels=n,
            flags=draw(u8),
            supply=draw(u16),
            **{k: draw(st.lists(u16, min_size=n, max_size=n)) for k in ("pressure", "flex", "monitor", "duty")},
        )
    elif kind == "ACK":
        m.update(acked_seq=draw(u16), acked_type=draw(u8))
    elif kind == "NACK":
        m.update(nacked_seq=draw(u16), nacked_type=draw(u8), error=draw(st.integers(1, 5)))
    elif kind == "FAULT":
        m.update(code=draw(st.integers(1, 4)), channel=draw(u8), detail=draw(u16))
    return m


def expected_payload(m: dict) -> bytes:
    """The payload layout of docs/protocol.md, written independently with struct."""
    kind = m["type"]
    if kind == "START":
        return struct.pack("<H", m["rate_hz"])
    if kind == "SET_DUTY":
        return struct.pack(f"<{len(m['duty'])}H", *m["duty"])
    if kind == "INFO":
        return struct.pack(
            "<3BBBBBBHHHHHHI",
            *m["fw_version"],
            m["protocol_version"],
            m["adc_bits"],
            m["pwm_bits"],
            m["n_channels"],
            0,
            m["adc_vref_mv"],
            m["supply_divider_milli"],
            m["pwm_high_mv"],
            m["max_rate_hz"],
            m["watchdog_ms"],
            m["overpressure_counts"],
            m["serial"],
        )
    if kind == "SAMPLE":
        n = m["n_channels"]
        return struct.pack(
            f"<BBH{4 * n}H", n, m["flags"], m["supply"], *m["pressure"], *m["flex"], *m["monitor"], *m["duty"]
        )
    if kind == "ACK":
        return struct.pack("<HB", m["acked_seq"], m["acked_type"])
    if kind == "NACK":
        return struct.pack("<HBB", m["nacked_seq"], m["nacked_type"], m["error"])
    if kind == "FAULT":
        return struct.pack("<BBH", m["code"], m["channel"], m["detail"])
    return b""


@settings(max_examples=300, deadline=None)
@given(messages())
def test_rust_frames_decode_and_verify_with_the_oracles(m: dict) -> None:
    wire = io.encode_message(m)
    version, msg_type, seq, t_us, payload = oracle_decode(wire)
    assert (version, msg_type, seq, t_us) == (1, TYPES[m["type"]], m["seq"], m["t_us"])
    assert payload == expected_payload(m)


@settings(max_examples=300, deadline=None)
@given(messages())
def test_oracle_frames_decode_in_rust(m: dict) -> None:
    wire = oracle_frame(TYPES[m["type"]], m["seq"], m["t_us"], expected_payload(m))
    got = io.decode_frame(wire)
    got.pop("error_name", None)
    got.pop("code_name", None)
    assert got == m
    dec = io.StreamDecoder()
    assert [f["seq"] for f in dec.feed(wire)] == [m["seq"]]


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=200))
def test_crc16_matches_the_crc_package(data: bytes) -> None:
    assert io.crc16(data) == CRC.checksum(data)


def test_crc_check_value() -> None:
    assert io.crc16(b"123456789") == CRC.checksum(b"123456789") == 0x29B1


def test_golden_vectors_verify_with_the_oracles_and_decode_in_rust() -> None:
    lines = [ln.split(" ", 1) for ln in GOLDEN.read_text().splitlines() if ln and not ln.startswith("#")]
    assert len(lines) >= 11
    seen = set()
    for name, hexwire in lines:
        wire = bytes.fromhex(hexwire)
        _, msg_type, seq, t_us, _ = oracle_decode(wire)
        got = io.decode_frame(wire)
        assert TYPES[got["type"]] == msg_type and got["seq"] == seq and got["t_us"] == t_us, name
        assert io.encode_message(got) == wire, f"{name}: Rust re-encoding differs"
        seen.add(got["type"])
    assert seen == set(TYPES), "a golden vector for every message type"


@pytest.mark.parametrize(
    "version,msg_type,payload,why",
    [
        (2, 0x05, b"", "version"),
        (1, 0x07, b"", "unknown message type"),
        (1, 0x02, b"\x0a", "payload of 1 bytes"),
    ],
)
def test_oracle_made_invalid_frames_raise_protocol_error(version: int, msg_type: int, payload: bytes, why: str) -> None:
    wire = oracle_frame(msg_type, 1, 2, payload, version=version)
    assert io.encode_frame(1, 2, msg_type, payload, version=version) == wire
    with pytest.raises(io.ProtocolError, match=why):
        io.decode_frame(wire)
