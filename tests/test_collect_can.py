"""psg-collect with the Net F/T CAN load cell (``--loadcell can:socketcand:...``): the
emulator (``python -m psg.sim``) in its own process, python-can's stock socketcand client
in psg-collect's (real TCP), the frames decoded in Rust and pushed into the running sampler.
A CAN peer that goes silent leaves the forces missing and flagged stale, never carried
forward. Every wait is on a process's output or exit, or on the relay's byte counts."""

from __future__ import annotations

import json
import socket
import threading
from typing import Any

import numpy as np

import psg.dataset as D
from psg.dataset.features import FEATURE_NAMES, FORCE_NAMES
from psg.dataset.schema import FLAG_MISSING, source_stale_flag
from test_collect_e2e import (
    assert_contact_matches,
    check_ok,
    collect,
    collect_bg,
    finish,
    index,
    set_behaviour,
    sim,
    wait_recording,
)

EXIT_PORT = 3
FORCES = [FEATURE_NAMES.index(n) for n in FORCE_NAMES]
LOADCELL = 1  # quality.sources = (psoc, loadcell, mocap)


def can_url(ep: dict[str, Any], socketcand: str | None = None) -> str:
    return f"can:socketcand:{ep['can_bus']}@{socketcand or ep['socketcand']}?base_id={ep['can_base_id']:#x}"


class SilenceableRelay:
    """A TCP relay on 127.0.0.1 between python-can and the emulator's socketcand server.
    ``silent`` set: the server's bytes are swallowed (requests still reach it), so the
    box seems alive but never answers. ``answered`` is set once 20 frames went through."""

    def __init__(self, upstream: str) -> None:
        host, port = upstream.rsplit(":", 1)
        self.upstream = (host, int(port))
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.addr = f"127.0.0.1:{self.listener.getsockname()[1]}"
        self.silent = threading.Event()
        self.answered = threading.Event()
        self.frames = 0
        self.sockets: list[socket.socket] = []
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self) -> None:
        while True:
            try:
                client, _ = self.listener.accept()
            except OSError:  # closed
                return
            server = socket.create_connection(self.upstream)
            self.sockets += [client, server]
            threading.Thread(target=self._pump, args=(client, server, False), daemon=True).start()
            threading.Thread(target=self._pump, args=(server, client, True), daemon=True).start()

    def _pump(self, src: socket.socket, dst: socket.socket, from_server: bool) -> None:
        try:
            while data := src.recv(4096):
                if from_server:
                    if self.silent.is_set():
                        continue
                    self.frames += data.count(b"< frame ")
                    if self.frames >= 20:
                        self.answered.set()
                dst.sendall(data)
        except OSError:
            pass

    def close(self) -> None:
        self.listener.close()
        for s in self.sockets:
            s.close()


def test_can_loadcell_records_forces_through_python_can_socketcand(tmp_path):
    with sim("--seed", "3") as (proc, ep):
        set_behaviour(proc, "tip")
        out = collect(
            "--port",
            ep["psoc"],
            "--loadcell",
            can_url(ep),
            "--mocap",
            f"natnet://{ep['natnet']}",
            "--scenario",
            "osc-tip",
            "--duration",
            "1.5",
            "--out",
            tmp_path / "ds",
            "--quiet",
        )
    assert out.returncode == 0, out.stderr
    check_ok(tmp_path / "ds")
    (e,) = D.load(tmp_path / "ds").episodes
    assert len(e.data) == 15 and e.meta["complete"] and e.meta["vented"] == "confirmed"
    assert e.meta["unmapped_features"] == []
    forces = e.data[1:, FORCES]  # row 0 may precede the first answer
    assert np.isfinite(forces).all()
    assert_contact_matches(e)  # tip contact builds a force the box reports over CAN
    assert np.allclose(forces * 32, np.round(forces * 32))  # 16-bit counts at 32 counts/N: the CAN layout's
    age = e.quality["age_loadcell_ms"].to_numpy()[1:]
    assert np.nanmax(age) < 100  # requested at 50 Hz
    flags = e.quality["flags"].to_numpy()[1:]
    assert not (flags & source_stale_flag(LOADCELL)).any()


def test_can_loadcell_with_emulate_defaults_to_the_emulators_socketcand(tmp_path):
    out = collect(
        "--emulate",
        "--loadcell",
        "can:socketcand:can0",
        "--scenario",
        "osc-tip",
        "--duration",
        "1.5",
        "--out",
        tmp_path / "ds",
        "--quiet",
    )
    assert out.returncode == 0, out.stderr
    check_ok(tmp_path / "ds")
    (e,) = D.load(tmp_path / "ds").episodes
    assert np.isfinite(e.data[1:, FORCES]).all()
    assert_contact_matches(e)


def test_a_silent_can_peer_leaves_the_forces_missing_and_stale(tmp_path):
    with sim("--behaviour", "tip") as (_, ep):
        relay = SilenceableRelay(ep["socketcand"])
        try:
            proc = collect_bg(
                "--port",
                ep["psoc"],
                "--loadcell",
                can_url(ep, relay.addr),
                "--mocap",
                "none",
                "--scenario",
                "osc-tip",
                "--samples",
                "40",
                "--out",
                tmp_path / "ds",
            )
            try:
                assert relay.answered.wait(30), "python-can never got answers through the relay"
                lines = wait_recording(proc)
                relay.silent.set()  # the box stops answering; the TCP link stays up
                finish(proc, lines)
            finally:
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
        finally:
            relay.close()
    assert proc.returncode == 0  # a silent load cell does not end the episode
    check_ok(tmp_path / "ds")
    (entry,) = index(tmp_path / "ds")
    assert entry["complete"] and entry["sample_count"] == 40
    assert entry["drops"] >= 1  # the unanswered requests are counted as lost samples
    (e,) = D.load(tmp_path / "ds").episodes
    forces, q = e.data[:, FORCES], e.quality
    flags, age = q["flags"].to_numpy(), q["age_loadcell_ms"].to_numpy()
    assert np.isfinite(forces).all(axis=1).any(), "forces came through before the silence"
    tail = slice(-15, None)  # the relay went silent well before the last 1.5 s of the 4 s episode
    assert np.isnan(forces[tail]).all(), "a silent box's last value was carried forward"
    assert (flags[tail] & source_stale_flag(LOADCELL)).all() and (flags[tail] & FLAG_MISSING).all()
    assert (age[tail] > 200).all() and (np.diff(age[tail]) > 0).all()  # the age of the last answer keeps growing
    stale = (flags & source_stale_flag(LOADCELL)) != 0
    assert np.isnan(forces[stale]).all()  # stale is never a value in the dataset


def test_unreachable_or_malformed_can_loadcell_exits_3_and_writes_nothing(tmp_path):
    with sim() as (_, ep):
        closed = socket.socket()
        closed.bind(("127.0.0.1", 0))
        port = closed.getsockname()[1]
        closed.close()  # nothing listens here now
        out = collect(
            "--port",
            ep["psoc"],
            "--loadcell",
            f"can:socketcand:can0@127.0.0.1:{port}",
            "--mocap",
            "none",
            "--scenario",
            "osc-free",
            "--samples",
            "5",
            "--out",
            tmp_path / "ds",
            "--quiet",
        )
        assert out.returncode == EXIT_PORT, out.stderr
        assert "cannot open the python-can bus" in out.stderr and f"127.0.0.1:{port}" in out.stderr
        assert json.loads(out.stdout)["exit_code"] == EXIT_PORT
        bad = collect(
            "--port",
            ep["psoc"],
            "--loadcell",
            "can:socketcand:can0",
            "--scenario",
            "osc-free",
            "--out",
            tmp_path / "ds",
        )
        assert bad.returncode == EXIT_PORT and "needs the server" in bad.stderr
    assert not (tmp_path / "ds").exists()
