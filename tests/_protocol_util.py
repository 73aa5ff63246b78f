"""Protocol v1 frames made with independent oracles (``struct`` and the PyPI ``cobs`` and
``crc`` packages), never with the Rust codec under test; layout in docs/protocol.md."""

from __future__ import annotations

import struct

from cobs import cobs
from crc import Calculator, Crc16

# CRC-16/IBM-3740 (poly 0x1021, init 0xFFFF): check("123456789") = 0x29B1.
CRC = Calculator(Crc16.IBM_3740.value)


def oracle_frame(msg_type: int, seq: int, t_us: int = 0, payload: bytes = b"", version: int = 1) -> bytes:
    """Wire bytes of one frame: COBS(header + payload + little-endian CRC) + 0x00."""
    raw = struct.pack("<BBHI", version, msg_type, seq, t_us) + payload
    return cobs.encode(raw + struct.pack("<H", CRC.checksum(raw))) + b"\x00"
