"""The atmospheric (gauge) reference on the emulator, through real ptys and processes: taken
only once the vented pressure is still (docs/protocol.md 4.1), a clear error when it never
is, re-taken after a reconnect, and a board that changed across a reconnect caught. Every
wait is on rows, a process's output or its exit, never a sleep."""

from __future__ import annotations

import json
import signal
from typing import Any

import numpy as np
import pytest

from psg import _psg_io as io
from psg.collect import cli
from test_collect_e2e import close_pipes, collect, collect_bg, finish, index, sim, wait_recording

REFERENCE_TOLERANCE_KPA = 1.5  # two settled references of one sensor: ~4 sigma of the difference of 50-sample means


def _rows_until(sampler: Any, cond: Any, what: str, timeout_rows: int = 400) -> np.ndarray:
    """Read rows (waiting in Rust) until ``cond(values of the newest row)`` holds."""
    seen = 0
    while seen < timeout_rows:
        batch = sampler.read(1.0)
        seen += max(len(batch["tick"]), 1)
        for row in batch["values"]:
            if cond(row):
                return row
    raise AssertionError(f"never {what}")


def test_a_run_started_right_after_a_pressurised_one_waits_for_the_atmosphere():
    # The evidence: a run started within ~0.4 s of a pressurised one read the
    # still-venting chamber (110 kPa) as the atmosphere.
    with io.Emulator(seed=3, robot="psg", behaviour="free") as emu:
        port = emu.endpoints()["psoc"]
        first = io.Sampler(port, rate_hz=50.0)
        first.start()
        try:
            rested = list(first.info["atmospheric_kpa"])  # the emulator boots vented, at rest
            assert first.info["atmosphere_settle_s"] > 0 and first.info["atmosphere_still_s"] == 1.0
            p0 = list(first.columns).index("psoc.pressure0_kpa")
            first.set_duty([0.6, 0.6, 0.6])  # about 140 kPa gauge on the emulator
            _rows_until(first, lambda r: r[p0] > 100.0, "pressurised")
        finally:
            first.stop()  # VENT, STOP: the chambers now vent with a ~0.2 s time constant
        second = io.Sampler(port, rate_hz=50.0)
        second.start()  # at once: the first vented samples still read far above the atmosphere
        try:
            info = second.info
            stats = second.stats()
        finally:
            second.stop()
    np.testing.assert_allclose(info["atmospheric_kpa"], rested, atol=REFERENCE_TOLERANCE_KPA)
    assert info["atmosphere_settle_s"] > 0 and info["atmosphere_samples"] >= 40  # the newer half of 1 s at 100 Hz
    assert stats["atmosphere"]["atmospheric_kpa"] == info["atmospheric_kpa"]
    assert stats["atmosphere"]["index"] == 1  # the first take of this session


def test_a_stuck_pressure_sensor_is_a_typed_error_and_psg_collect_exits_1(tmp_path):
    # The pressure sensor sits at its rail from START on: perfectly still, but no atmosphere.
    faults = json.dumps({"saturate_at_s": 0.0, "saturate_s": 60.0, "saturate_sensor": "pressure"})
    with sim("--faults", faults) as (_, ep):
        with pytest.raises(io.PressureNotSettled) as caught:
            with io.Sampler(ep["psoc"], rate_hz=10.0):
                pass
        assert isinstance(caught.value, TimeoutError) and "not still" in str(caught.value)
        out = collect(
            "--port",
            ep["psoc"],
            "--loadcell",
            "none",
            "--mocap",
            "none",
            "--scenario",
            "osc-free",
            "--samples",
            "20",
            "--out",
            tmp_path / "ds",
            "--quiet",
        )
    assert out.returncode == cli.EXIT_ERROR, out.stderr
    assert "atmospheric reference" in out.stderr and "not still" in out.stderr, out.stderr
    summary = json.loads(out.stdout)
    assert summary["exit_code"] == cli.EXIT_ERROR and summary["episodes"] == []
    assert not (tmp_path / "ds").exists(), "nothing may be written before the reference"


def test_a_board_that_changed_across_a_reconnect_stops_the_recording(tmp_path):
    link = tmp_path / "ttyPSG"  # the stable path each emulator points at its pty
    other_board = tmp_path / "other.toml"
    other_board.write_text("[board]\nserial = 777\n")  # another board of the same kind
    ds = tmp_path / "ds"
    args = ("--port", link, "--loadcell", "none", "--mocap", "none", "--scenario", "osc-free")
    with sim("--link", str(link)) as (first_sim, _):
        proc = collect_bg(*args, "--samples", "600", "--on-disconnect", "reconnect", "--out", ds, "--no-tare")
        try:
            lines = wait_recording(proc)
            first_sim.send_signal(signal.SIGINT)  # the board goes away ...
            first_sim.wait(timeout=30)
            with sim("--link", str(link), "--config", str(other_board)):  # ... and another comes back
                _, stderr = finish(proc, lines)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
                close_pipes(proc)
    assert proc.returncode == cli.EXIT_DISCONNECT, stderr
    assert "another INFO" in stderr and "serial" in stderr and "777" in stderr, stderr
    (entry,) = index(ds)  # the episode before the reconnect is kept, marked
    assert entry["end_reason"] == "disconnect" and not entry["complete"]
    assert entry["firmware"]["serial"] != 777


def test_board_difference_names_each_changed_field():
    before = {"serial": 4242, "adc_vref_mv": 5000, "n_channels": 3}
    assert cli.board_difference(before, dict(before)) == ""
    changed = cli.board_difference(before, {**before, "serial": 777, "adc_vref_mv": 3300})
    assert changed == "adc_vref_mv 5000 -> 3300, serial 4242 -> 777"
