"""psg-collect end to end, real processes: the emulator (``python -m psg.sim``) in its own
process reached over the pty (PSoC), RDT/UDP (load cell) and NatNet/UDP (mocap); the
virtual-time path through the same byte protocols; signals, disconnects, resume,
determinism. Every wait is on a process's output or exit, never a sleep."""

from __future__ import annotations

import json
import queue
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import psg.dataset as D
from psg.dataset.features import FEATURE_NAMES, FLEX_NAMES, FORCE_NAMES, MARKER_NAMES, PRESSURE_NAMES
from psg.dataset.schema import FLAG_DEVICE_FAULT, FLAG_MISSING, FLAG_VENTED

SCENARIOS = ("osc-free", "osc-tip", "rand-free", "rand-tip")
EXIT_PORT, EXIT_DATASET, EXIT_DISCONNECT = 3, 4, 5


class Lines:
    """The lines of a child's pipe, read by a thread, so a wait has a timeout (select on a
    buffered text pipe misses lines already buffered)."""

    def __init__(self, stream: Any) -> None:
        self.queue: queue.Queue[str] = queue.Queue()
        self.thread = threading.Thread(target=self._pump, args=(stream,), daemon=True)
        self.thread.start()

    def _pump(self, stream: Any) -> None:
        for line in stream:
            self.queue.put(line)
        self.queue.put("")  # EOF

    def next(self, timeout: float, what: str) -> str:
        try:
            line = self.queue.get(timeout=timeout)
        except queue.Empty:
            raise AssertionError(f"no {what} within {timeout} s") from None
        assert line, f"the process ended before printing {what}"
        return line


@contextmanager
def sim(*args: str) -> Iterator[tuple[subprocess.Popen, dict[str, Any]]]:
    """``python -m psg.sim`` in its own process; yields it and its endpoints line."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "psg.sim", *args],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    proc.lines = Lines(proc.stdout)  # type: ignore[attr-defined]
    try:
        endpoints = json.loads(proc.lines.next(30, "endpoints line"))  # type: ignore[attr-defined]
        proc.lines.next(10, "human line")  # type: ignore[attr-defined]
        yield proc, endpoints
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        close_pipes(proc)


def close_pipes(proc: subprocess.Popen) -> None:
    """After the exit: let the line readers reach EOF, then close every pipe."""
    for lines in (getattr(proc, "lines", None), getattr(proc, "err_lines", None)):
        if lines is not None:
            lines.thread.join(timeout=10)
    for stream in (proc.stdin, proc.stdout, proc.stderr):
        if stream is not None:
            stream.close()


def set_behaviour(proc: subprocess.Popen, behaviour: str) -> None:
    """Place or remove the bulb over the sim's stdin; returns once the sim has answered."""
    proc.stdin.write(f"behaviour {behaviour}\n")
    proc.stdin.flush()
    assert json.loads(proc.lines.next(10, "behaviour answer")) == {"behaviour": behaviour}  # type: ignore[attr-defined]


def port_args(ep: dict[str, Any]) -> list[str]:
    """The psg-collect arguments psg.sim prints for pasting (its "collect_args"), as a user would paste them."""
    assert ep["collect_args"] == [
        "--port",
        ep["psoc"],
        "--loadcell",
        f"rdt://{ep['rdt']}",
        "--mocap",
        f"natnet://{ep['natnet']}",
    ]
    return list(ep["collect_args"])


def collect(*args: Any, timeout: float = 90) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "psg.collect", *map(str, args)], capture_output=True, text=True, timeout=timeout
    )


def collect_bg(*args: Any) -> subprocess.Popen:
    """A recording psg-collect (live display on, so it announces the first journaled rows on stderr)."""
    return subprocess.Popen(
        [sys.executable, "-m", "psg.collect", *map(str, args)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def wait_recording(proc: subprocess.Popen) -> Lines:
    """Returns once psg-collect says its first rows are journaled; its further stderr lines."""
    lines = proc.err_lines = Lines(proc.stderr)  # type: ignore[attr-defined]
    line = lines.next(60, "'recording' line")
    assert "recording" in line, line
    return lines


def finish(proc: subprocess.Popen, lines: Lines) -> tuple[str, str]:
    """Wait for the exit; (stdout, the rest of stderr up to its EOF)."""
    proc.wait(timeout=30)
    stdout = proc.stdout.read()
    rest = []
    while line := lines.queue.get(timeout=10):
        rest.append(line)
    close_pipes(proc)
    return stdout, "".join(rest)


def index(root: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (root / "meta" / "episodes.jsonl").read_text().splitlines()]


def check_ok(root: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "psg.dataset", "check", str(root)], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stdout + out.stderr


def cols(names: tuple[str, ...] | list[str]) -> list[int]:
    return [FEATURE_NAMES.index(n) for n in names]


def assert_features_delivered(ep: D.Episode) -> None:
    """Every source filled its features; a NaN is only an occluded marker, and flagged."""
    x = ep.data
    assert x.shape[1] == 99
    for group in (PRESSURE_NAMES, FLEX_NAMES, FORCE_NAMES):
        assert np.isfinite(x[1:, cols(group)]).all(), group  # row 0 may precede a source's first packet
    markers = x[1:, cols(MARKER_NAMES)]
    assert np.isfinite(markers).mean() > 0.9  # occlusions are rare
    flags = ep.quality["flags"].to_numpy()
    assert ((flags & FLAG_MISSING) != 0)[np.isnan(x).any(axis=1)].all()


def assert_contact_matches(ep: D.Episode) -> None:
    force = np.abs(ep.data[:, cols(FORCE_NAMES)])
    if ep.meta["behaviour"] == "tip":
        assert np.nanmax(force) > 3.0, "tip contact must build a contact force"
    else:
        assert np.nanmax(force) < 1.0, "free bending touches nothing"


def test_every_scenario_real_time_against_the_emulator_process(tmp_path):
    with sim("--seed", "3") as (proc, ep):
        for scenario in SCENARIOS:
            set_behaviour(proc, scenario.split("-")[1])
            out = collect(
                *port_args(ep), "--scenario", scenario, "--duration", "1.5", "--out", tmp_path / scenario, "--quiet"
            )
            assert out.returncode == 0, out.stderr
            summary = json.loads(out.stdout)
            assert [e["scenario"] for e in summary["episodes"]] == [scenario]
            check_ok(tmp_path / scenario)
            (e,) = D.load(tmp_path / scenario).episodes
            assert len(e.data) == 15 and e.meta["complete"] and e.meta["vented"] == "confirmed"
            assert e.meta["source"] == "rig" and e.meta["firmware"]["n_channels"] == 3
            assert e.meta["unmapped_features"] == []
            assert_features_delivered(e)
            assert_contact_matches(e)
            q = e.quality
            assert np.array_equal(q["frame_index"].to_numpy(), np.arange(15))
            ts = q["timestamp"].to_numpy()
            assert np.allclose(np.diff(ts), 0.1, atol=0.05)  # 10 Hz on the host clock (loose: the CI machine is loaded)
            assert np.all(np.diff(q["device_time_us"].to_numpy()) > 0)
            assert (
                np.nanmax(q["age_loadcell_ms"].to_numpy()) < 500 and np.nanmax(q["age_mocap_ms"].to_numpy()) < 500
            )  # fresh, not stale
            duty = q["duty_1"].to_numpy()[
                2:
            ]  # the first command goes out with the first ticks: rows before read vented
            assert 0.5 - 1e-6 <= duty.min() and duty.max() <= 0.78 + 1e-6


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_vents_saves_and_exits_128_plus_signal(tmp_path, sig):
    with sim("--behaviour", "tip") as (_, ep):
        proc = collect_bg(*port_args(ep), "--scenario", "osc-tip", "--samples", "600", "--out", tmp_path / "ds")
        try:
            lines = wait_recording(proc)
            proc.send_signal(sig)
            stdout, stderr = finish(proc, lines)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
                close_pipes(proc)
    assert proc.returncode == 128 + sig, stderr
    (entry,) = index(tmp_path / "ds")
    assert entry["end_reason"] == sig.name and entry["complete"] is False
    assert entry["vented"] == "confirmed"  # a row after the vent carries the device's own VENTED flag
    assert 1 <= entry["sample_count"] < 600
    assert f"{sig.name} (incomplete)" in stdout
    check_ok(tmp_path / "ds")
    assert not list((tmp_path / "ds" / "journal").glob("*.psgj"))  # joined, not left for recovery


def test_sigint_in_virtual_time_vents_and_saves(tmp_path):
    proc = collect_bg(
        "--emulate", "--virtual-time", "--scenario", "rand-tip", "--samples", "200000", "--out", tmp_path / "ds"
    )
    try:
        lines = wait_recording(proc)
        proc.send_signal(signal.SIGINT)
        _, stderr = finish(proc, lines)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
            close_pipes(proc)
    assert proc.returncode == 130, stderr
    (entry,) = index(tmp_path / "ds")
    assert entry["end_reason"] == "SIGINT" and 1 <= entry["sample_count"] < 200000
    # the vent beat the duty schedule on the sampler thread: a later row shows the device vented
    assert entry["vented"] == "confirmed"
    check_ok(tmp_path / "ds")


def test_disconnect_fault_saves_up_to_the_disconnect_and_exits_5(tmp_path):
    # from START: the reference's 1 s settle, then about 1 s of the episode
    faults = json.dumps({"disconnect_at_s": 2.0, "reconnect_after_s": 60.0})
    with sim("--faults", faults) as (_, ep):
        # --no-tare: the fault is timed from START, and a tare's settle wait would come first
        out = collect(
            *port_args(ep),
            "--scenario",
            "rand-free",
            "--samples",
            "300",
            "--out",
            tmp_path / "ds",
            "--quiet",
            "--no-tare",
        )
    assert out.returncode == EXIT_DISCONNECT, out.stderr
    (entry,) = index(tmp_path / "ds")
    assert entry["end_reason"] == "disconnect" and entry["complete"] is False
    assert entry["disconnects"] >= 1
    assert 5 <= entry["sample_count"] <= 20  # about 1 s at 10 Hz, then the link went away
    check_ok(tmp_path / "ds")
    assert json.loads(out.stdout)["exit_code"] == EXIT_DISCONNECT


def test_reconnect_continues_in_a_new_episode(tmp_path):
    link = tmp_path / "ttyPSG"  # the stable path the emulator keeps pointing at its current pty
    faults = json.dumps({"disconnect_at_s": 2.0, "reconnect_after_s": 0.5})
    with sim("--link", str(link), "--faults", faults) as (_, ep):
        out = collect(
            "--port",
            link,
            "--loadcell",
            f"rdt://{ep['rdt']}",
            "--mocap",
            f"natnet://{ep['natnet']}",
            "--scenario",
            "osc-free",
            "--samples",
            "40",
            "--on-disconnect",
            "reconnect",
            "--out",
            tmp_path / "ds",
            "--quiet",
            "--no-tare",
        )  # the fault is timed from START, before a tare would end
    assert out.returncode == EXIT_DISCONNECT, out.stderr  # not 0: the first episode is incomplete
    assert json.loads(out.stdout)["exit_code"] == EXIT_DISCONNECT
    first, second = index(tmp_path / "ds")
    assert first["end_reason"] == "disconnect" and not first["complete"]
    assert second["end_reason"] == "completed" and second["complete"]
    assert first["sample_count"] + second["sample_count"] == 40  # the rest of the samples, numbering without gaps
    check_ok(tmp_path / "ds")
    # The new session re-took the reference, from still pressure: the board came back
    # vented by its watchdog, its chambers still emptying from the pattern's 0.5-0.78 duty.
    before, after = first["atmosphere"], second["atmosphere"]
    assert before["source"] == after["source"] == "captured"
    assert after["settle_s"] > 0 and after["still_s"] == 1.0 and after["still_kpa"] == 1.0
    assert after["samples"] >= 40  # the newer half of a 1 s window at 100 Hz
    np.testing.assert_allclose(after["kpa"], before["kpa"], atol=1.5)  # the noise of 50-sample means


def test_killed_emulator_process_is_a_disconnect(tmp_path):
    with sim() as (sim_proc, ep):
        proc = collect_bg(*port_args(ep), "--scenario", "osc-free", "--samples", "600", "--out", tmp_path / "ds")
        try:
            lines = wait_recording(proc)
            sim_proc.kill()  # the pty master closes with the process
            sim_proc.wait()
            _, stderr = finish(proc, lines)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
                close_pipes(proc)
    assert proc.returncode == EXIT_DISCONNECT, stderr
    (entry,) = index(tmp_path / "ds")
    assert entry["end_reason"] == "disconnect" and 1 <= entry["sample_count"] < 600
    check_ok(tmp_path / "ds")


def test_port_that_is_not_a_device_exits_3_and_writes_nothing(tmp_path):
    not_a_tty = tmp_path / "ttyFAKE"
    not_a_tty.write_bytes(b"")
    out = collect("--port", not_a_tty, "--scenario", "osc-free", "--samples", "5", "--out", tmp_path / "ds", "--quiet")
    assert out.returncode == EXIT_PORT
    assert "cannot open the device" in out.stderr and json.loads(out.stdout)["exit_code"] == EXIT_PORT
    assert not (tmp_path / "ds").exists()
    out = collect("--port", not_a_tty, "--loadcell", "can:can0:1", "--scenario", "osc-free", "--out", tmp_path / "ds")
    assert out.returncode == EXIT_PORT and "python-can" in out.stderr and not (tmp_path / "ds").exists()


def test_virtual_time_all_scenarios_full_byte_path(tmp_path):
    out = collect(
        "--emulate",
        "--virtual-time",
        "--scenario",
        "all",
        "--samples",
        "300",
        "--seed",
        "5",
        "--out",
        tmp_path / "ds",
        "--quiet",
    )
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert len(lines) == 1 and out.stderr == ""  # --quiet: one JSON summary, nothing else
    summary = json.loads(lines[0])
    assert [e["scenario"] for e in summary["episodes"]] == list(SCENARIOS)
    check_ok(tmp_path / "ds")
    ds = D.load(tmp_path / "ds")
    for e in ds.episodes:
        assert len(e.data) == 300 and e.meta["complete"] and e.meta["virtual_time"]
        assert e.meta["rate_hz_achieved"] == pytest.approx(10.0)  # rig time, not wall time
        assert e.meta["vented"] == "shutdown"  # the sampler's last tick sent VENT and STOP itself
        assert_features_delivered(e)
        assert_contact_matches(e)
        ts = e.quality["timestamp"].to_numpy()
        assert np.array_equal(ts, np.arange(300) / 10.0)  # exact multiples of 1/fps, not 0.09999999999999998
    # the actuation in the metadata reproduces the recorded commands
    from psg.collect.actuation import make_pattern

    rand = ds.episodes[2]
    act = {k: v for k, v in rand.meta["actuation"].items() if k not in ("pattern", "n_channels")}
    p = make_pattern("random", n_channels=3, seed=act.pop("seed"), low=act.pop("low"), high=act.pop("high"), **act)
    expect = np.array([p.duty_at(k / 10.0) for k in range(1, 300)])
    got = np.stack([rand.quality[f"duty_{i}"].to_numpy()[1:] for i in (1, 2, 3)], axis=1)
    assert np.allclose(got, expect, atol=2e-5)  # 16-bit duty on the wire


def test_virtual_time_same_seed_same_values(tmp_path):
    def run(name: str, seed: int) -> np.ndarray:
        out = collect(
            "--emulate",
            "--virtual-time",
            "--scenario",
            "rand-tip",
            "--samples",
            "200",
            "--seed",
            seed,
            "--out",
            tmp_path / name,
            "--quiet",
        )
        assert out.returncode == 0, out.stderr
        (e,) = D.load(tmp_path / name).episodes
        return np.concatenate(
            [e.data, np.stack([e.quality[c].to_numpy().astype(float) for c in ("device_time_us", "flags")], 1)], 1
        )

    a, b, c = run("a", 7), run("b", 7), run("c", 8)
    np.testing.assert_array_equal(a, b)  # NaN (occlusions) in the same places too
    assert not np.array_equal(np.nan_to_num(a), np.nan_to_num(c))


def test_resume_continues_numbering_and_refuses_a_mismatch(tmp_path):
    root = tmp_path / "ds"
    base = ["--emulate", "--virtual-time", "--samples", "30", "--out", root, "--quiet"]
    assert collect(*base, "--scenario", "osc-free").returncode == 0
    again = collect(*base, "--scenario", "rand-tip")
    assert again.returncode == EXIT_DATASET and "--resume" in again.stderr
    assert collect(*base, "--scenario", "all", "--resume").returncode == 0
    assert [e["episode_index"] for e in index(root)] == [0, 1, 2, 3, 4]
    assert [e["scenario"] for e in index(root)] == ["osc-free", *SCENARIOS]
    mismatch = collect(*base, "--scenario", "osc-tip", "--resume", "--rate", "20")
    assert mismatch.returncode == EXIT_DATASET and "fps" in mismatch.stderr
    nomocap = collect(*base, "--scenario", "osc-tip", "--resume", "--mocap", "none")
    assert nomocap.returncode == EXIT_DATASET and "quality.columns" in nomocap.stderr
    assert len(index(root)) == 5
    check_ok(root)


def test_bench_collect_json_measures_cpu_against_a_separate_emulator():
    out = subprocess.run(
        [sys.executable, "-m", "psg.bench", "collect", "--json", "--cpu-seconds", "3"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    r = json.loads(out.stdout)
    assert r["cpu_note"] is None, r["cpu_note"]
    assert 0 < r["cpu_percent_of_core"] < 50 and r["cpu_window_s"] >= 1.0
    assert r["emulator_cpu_percent_of_core"] > 0 and r["write_s"] > 0 and r["read_s"] > 0


def test_board_that_vents_itself_ends_the_episode_and_is_not_repressurised(tmp_path):
    # A saturated pressure reading trips the board's OVERPRESSURE vent 2 s in; psg-collect
    # must not lift the vent by commanding its pattern again: it saves, marks and exits 6.
    faults = json.dumps(
        {"saturate_at_s": 2.0, "saturate_s": 30.0, "saturate_sensor": "pressure", "saturate_channel": 1}
    )  # from START: 1 s for the atmospheric reference, then about 1 s of the episode
    with sim("--faults", faults) as (_, ep):
        out = collect(
            *port_args(ep),
            "--scenario",
            "rand-free",
            "--samples",
            "300",
            "--out",
            tmp_path / "ds",
            "--quiet",
            "--no-tare",
        )
    assert out.returncode == 6, out.stderr
    (entry,) = index(tmp_path / "ds")
    assert entry["end_reason"] == "device vented (overpressure)" and entry["complete"] is False
    assert 5 <= entry["sample_count"] < 300
    check_ok(tmp_path / "ds")
    assert entry["vented"] == "confirmed"
    (e,) = D.load(tmp_path / "ds").episodes
    last = {k: e.quality[k].to_numpy()[-1] for k in ("duty_1", "duty_2", "duty_3", "flags")}
    assert last["duty_1"] == last["duty_2"] == last["duty_3"] == 0.0, last  # vented, and not re-commanded
    assert last["flags"] & FLAG_VENTED and last["flags"] & FLAG_DEVICE_FAULT, last


def test_board_that_vents_itself_while_the_load_cell_is_tared_is_not_repressurised(tmp_path):
    # The same fault 1.5 s in (after the atmospheric reference's 1 s settle): it comes during
    # the tare (the pressure's settle wait), before the episode. Nothing may re-command the
    # board: exit 6, and no episode is written.
    faults = json.dumps(
        {"saturate_at_s": 1.5, "saturate_s": 30.0, "saturate_sensor": "pressure", "saturate_channel": 1}
    )
    with sim("--faults", faults) as (_, ep):
        out = collect(
            *port_args(ep), "--scenario", "rand-free", "--samples", "300", "--out", tmp_path / "ds", "--quiet"
        )
    assert out.returncode == 6, out.stderr
    assert "vented itself" in out.stderr and "before the episode" in out.stderr
    assert json.loads(out.stdout)["episodes"] == []
