"""``python -m psg.bench decode [--json] [--frames N]``: stream-decode throughput.

The same byte stream of protocol v1 SAMPLE frames (3 channels, 40 bytes each on
the wire) is decoded, in one process, by

- Rust: ``StreamDecoder.decode_samples`` fed in ``--chunk``-byte reads (as from a
  serial port), returning numpy columns: no Python object per frame;
- Python: a straightforward pure-Python decoder (split on 0x00, ``cobs.decode``,
  CRC with the ``crc`` package's table-driven calculator, ``struct`` unpacking,
  sequence-gap tracking), on the first ``--python-frames`` frames of that stream.

Both decoders' outputs are compared on the shared prefix (``agree``). Reported
figures are medians of ``--repeats`` runs. Targets (issue 2): ``rust_frames_per_s``
>= 2e6 and ``ratio`` >= 50.
"""

from __future__ import annotations

import argparse
import json
import statistics
import struct
import sys
import time
from typing import Any

import numpy as np

N_CHANNELS = 3
SAMPLE_TYPE = 0x82


def make_stream(frames: int, seed: int = 0) -> bytes:
    """`frames` SAMPLE frames with random counts and consecutive seq, encoded by Rust."""
    from psg._psg_io import encode_message

    rng = np.random.default_rng(seed)
    counts = rng.integers(0, 4096, size=(frames, 4, N_CHANNELS), dtype=np.uint16)
    supply = rng.integers(2000, 2100, size=frames, dtype=np.uint16)
    out = bytearray()
    for i in range(frames):
        c = counts[i].tolist()
        out += encode_message(
            {
                "type": "SAMPLE",
                "seq": i & 0xFFFF,
                "t_us": (i * 100_000) & 0xFFFFFFFF,
                "n_channels": N_CHANNELS,
                "flags": 0,
                "supply": int(supply[i]),
                "pressure": c[0],
                "flex": c[1],
                "monitor": c[2],
                "duty": c[3],
            }
        )
    return bytes(out)


class PythonDecoder:
    """The pure-Python reference: what one would write without the Rust core."""

    def __init__(self) -> None:
        from cobs import cobs
        from crc import Calculator, Crc16

        self._cobs_decode = cobs.decode
        self._crc = Calculator(Crc16.IBM_3740.value, optimized=True).checksum
        self._pending = b""
        self.frames = self.crc_errors = self.malformed = self.seq_gaps = 0
        self._last_seq: int | None = None

    def feed(self, chunk: bytes) -> list[tuple]:
        """Returns (seq, t_us, flags, supply, pressure, flex, monitor, duty) per SAMPLE."""
        parts = (self._pending + chunk).split(b"\x00")
        self._pending = parts.pop()
        out = []
        for part in parts:
            if not part:
                continue
            if len(part) > 63:
                self.malformed += 1
                continue
            try:
                raw = self._cobs_decode(part)
            except Exception:  # cobs.DecodeError
                self.malformed += 1
                continue
            if len(raw) < 10:
                self.malformed += 1
                continue
            if self._crc(raw[:-2]) != struct.unpack_from("<H", raw, len(raw) - 2)[0]:
                self.crc_errors += 1
                continue
            version, msg_type, seq, t_us = struct.unpack_from("<BBHI", raw)
            if version != 1:
                self.malformed += 1
                continue
            self.frames += 1
            if self._last_seq is not None and seq != (self._last_seq + 1) & 0xFFFF:
                self.seq_gaps += 1
            self._last_seq = seq
            if msg_type != SAMPLE_TYPE:
                continue
            n = raw[8]
            if len(raw) != 8 + 4 + 8 * n + 2:
                self.malformed += 1
                continue
            flags, supply = struct.unpack_from("<BH", raw, 9)
            v = struct.unpack_from(f"<{4 * n}H", raw, 12)
            out.append((seq, t_us, flags, supply, v[:n], v[n : 2 * n], v[2 * n : 3 * n], v[3 * n :]))
        return out


def _chunks(data: bytes, size: int) -> list[bytes]:
    return [data[i : i + size] for i in range(0, len(data), size)]


def time_rust(stream: bytes, chunk: int) -> tuple[float, dict[str, Any]]:
    from psg._psg_io import StreamDecoder

    reads = _chunks(stream, chunk)
    dec = StreamDecoder()
    t0 = time.perf_counter()
    outs = [dec.decode_samples(r) for r in reads]
    dt = time.perf_counter() - t0
    return dt, {"outs": outs, "stats": dec.stats}


def time_python(stream: bytes, chunk: int) -> tuple[float, list[tuple], PythonDecoder]:
    reads = _chunks(stream, chunk)
    dec = PythonDecoder()
    t0 = time.perf_counter()
    rows: list[tuple] = []
    for r in reads:
        rows += dec.feed(r)
    dt = time.perf_counter() - t0
    return dt, rows, dec


def outputs_agree(rust_outs: list[dict[str, Any]], py_rows: list[tuple]) -> bool:
    n = len(py_rows)
    seq = np.concatenate([o["seq"] for o in rust_outs])[:n]
    pressure = np.concatenate([o["pressure"] for o in rust_outs])[:n]
    duty = np.concatenate([o["duty"] for o in rust_outs])[:n]
    return (
        len(seq) == n
        and seq.tolist() == [r[0] for r in py_rows]
        and pressure.tolist() == [list(r[4]) for r in py_rows]
        and duty.tolist() == [list(r[7]) for r in py_rows]
    )


def run(frames: int, python_frames: int, repeats: int, chunk: int) -> dict[str, Any]:
    stream = make_stream(frames)
    frame_len = len(stream) // frames
    py_stream = stream[: min(python_frames, frames) * frame_len]
    rust_s, py_s = [], []
    agree = True
    for _ in range(repeats):
        dt, res = time_rust(stream, chunk)
        assert res["stats"]["frames"] == frames and res["stats"]["crc_errors"] == 0, res["stats"]
        rust_s.append(dt)
        dt, rows, pdec = time_python(py_stream, chunk)
        assert pdec.frames == len(py_stream) // frame_len and pdec.crc_errors == 0
        py_s.append(dt)
        agree = agree and outputs_agree(res["outs"], rows)
    rust_t, py_t = statistics.median(rust_s), statistics.median(py_s)
    n_py = len(py_stream) // frame_len
    rust_fps, py_fps = frames / rust_t, n_py / py_t
    return {
        "frames": frames,
        "python_frames": n_py,
        "bytes_per_frame": frame_len,
        "chunk_bytes": chunk,
        "repeats": repeats,
        "rust_frames_per_s": round(rust_fps),
        "python_frames_per_s": round(py_fps),
        "ratio": round(rust_fps / py_fps, 1),
        "rust_mb_per_s": round(len(stream) / rust_t / 1e6, 1),
        "python_mb_per_s": round(len(py_stream) / py_t / 1e6, 2),
        "rust_frames_per_s_best": round(frames / min(rust_s)),
        "agree": agree,
        "target_met": rust_fps >= 2e6 and rust_fps / py_fps >= 50,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m psg.bench decode")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object")
    p.add_argument("--frames", type=int, default=200_000, help="SAMPLE frames in the stream (Rust decodes all)")
    p.add_argument(
        "--python-frames", type=int, default=20_000, help="frames of the same stream the Python decoder times"
    )
    p.add_argument("--repeats", type=int, default=5, help="timing runs; medians are reported")
    p.add_argument("--chunk", type=int, default=4096, help="bytes per read fed to each decoder")
    a = p.parse_args(argv)
    if a.frames < 1 or a.python_frames < 1 or a.repeats < 1 or a.chunk < 1:
        p.error("--frames, --python-frames, --repeats and --chunk must be positive")
    r = run(a.frames, a.python_frames, a.repeats, a.chunk)
    if a.json:
        print(json.dumps(r))
        return 0
    from rich.table import Table

    from psg.util.console import print_table

    t = Table(
        "metric",
        "Rust (psg_io)",
        "pure Python",
        title=f"protocol v1 stream decode: SAMPLE, {N_CHANNELS} channels, "
        f"{r['bytes_per_frame']} B/frame, {a.chunk} B reads, median of {a.repeats}",
    )
    t.add_row("frames decoded", f"{r['frames']:,}", f"{r['python_frames']:,}")
    t.add_row("frames / s", f"{r['rust_frames_per_s']:,} (target >= 2,000,000)", f"{r['python_frames_per_s']:,}")
    t.add_row("MB / s", f"{r['rust_mb_per_s']}", f"{r['python_mb_per_s']}")
    t.add_row("speed-up", f"{r['ratio']}x (target >= 50)", "")
    t.add_row("outputs agree", str(r["agree"]), "")
    print_table(t)
    return 0


if __name__ == "__main__":
    sys.exit(main())
