"""The instruments of ``python -m psg.sim`` read from another process: the
emulator runs as a subprocess, the clients here speak to it over real UDP and
TCP on 127.0.0.1. UDP loss is injected through its config file and shows up
as sequence gaps the client counts itself."""

from __future__ import annotations

import json
import math
import selectors
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator

import pytest

from psg._psg_io import natnet_connect, natnet_decode, natnet_request, rdt_decode, rdt_request
from psg.peripherals import CanLoadCell, CanLoadCellConfig

LOSS_TOML = """
[rdt]
rate_hz = 500.0
loss = { rate = 0.3, seed = 5 }

[natnet]
loss = { rate = 0.3, seed = 6 }
"""


def _addr(endpoint: str) -> tuple[str, int]:
    host, port = endpoint.split(":")
    return host, int(port)


@pytest.fixture(scope="module")
def sim(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict]:
    cfg = tmp_path_factory.mktemp("sim") / "loss.toml"
    cfg.write_text(LOSS_TOML)
    proc = subprocess.Popen(
        [sys.executable, "-m", "psg.sim", "--config", str(cfg), "--seed", "3"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        with selectors.DefaultSelector() as sel:
            sel.register(proc.stdout, selectors.EVENT_READ)
            assert sel.select(timeout=30), "psg.sim printed nothing in 30 s"
        yield json.loads(proc.stdout.readline())
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            _, err = proc.communicate(timeout=10)  # also closes the pipes
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
    assert proc.returncode == 0, err


def test_python_can_reads_the_emulator_process(sim: dict) -> None:
    host, port = _addr(sim["socketcand"])
    with CanLoadCell(
        CanLoadCellConfig(host=host, port=port, base_id=sim["can_base_id"], channel=sim["can_bus"])
    ) as cell:
        samples = [cell.read(timeout_s=2.0) for _ in range(5)]
    assert all(math.isfinite(v) for s in samples for v in s.wrench)
    assert [s.sample for s in samples] == [(samples[0].sample + k) % 65536 for k in range(5)]
    assert cell.stats.malformed == 0


def test_rdt_loss_in_the_emulator_shows_as_sequence_gaps(sim: dict) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(5.0)
        sock.sendto(rdt_request("realtime"), _addr(sim["rdt"]))
        seqs = []
        while len(seqs) < 150:
            (rec,) = rdt_decode(sock.recvfrom(2048)[0])
            seqs.append(rec["rdt_sequence"])
            assert all(math.isfinite(v) for v in rec["wrench"])
        sock.sendto(rdt_request("stop"), _addr(sim["rdt"]))
    gaps = sum(b - a - 1 for a, b in zip(seqs, seqs[1:]))
    assert seqs == sorted(seqs)
    lost = gaps / (gaps + len(seqs))
    assert 0.15 < lost < 0.45, f"30 % loss configured, saw {lost:.0%}"


def test_natnet_from_the_emulator_process(sim: dict) -> None:
    server = _addr(sim["natnet"])
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(5.0)
        sock.sendto(natnet_connect(), server)
        frames: list[dict] = []
        deadline = time.monotonic() + 10.0
        while len(frames) < 60 and time.monotonic() < deadline:
            d = natnet_decode(sock.recvfrom(65536)[0])
            if d["message_id"] == 7:
                frames.append(d)
                if len(frames) % 20 == 0:
                    sock.sendto(natnet_request(10), server)  # keep-alive
        sock.sendto(natnet_request(9), server)
    assert len(frames) == 60
    numbers = [f["frame_number"] for f in frames]
    gaps = sum(b - a - 1 for a, b in zip(numbers, numbers[1:]))
    assert gaps > 0, "30 % frame loss configured"
    markers = frames[-1]["labeled_markers_mm"]
    assert len(markers) == 30
    visible = [pos for *_ids, pos, occluded in markers if not occluded]
    assert visible and all(all(math.isfinite(c) for c in p) for p in visible)
    # Markers sit on fingers a few cm to ~15 cm from the gripper centre.
    assert max(math.dist(p, (0.0, 0.0, 0.0)) for p in visible) < 500.0
