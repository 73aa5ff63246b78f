"""psg-collect's load-cell tare (the emulator's load cell powers up with a ~5 N offset) and
its exit codes, each code against the --help text. Real processes on the emulator."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

import psg.dataset as D
from psg.collect import cli
from psg.dataset.features import FORCE_NAMES

NOISE_BOUND_N = 0.5  # |F| bound at rest when tared: the emulated sensor's noise is 0.05 N per axis


def collect(*args: Any, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "psg.collect", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def force_magnitude(root: Path) -> tuple[np.ndarray, dict[str, Any]]:
    ds = D.load(root)
    (ep,) = ds.episodes
    f = ep.data[:, ds.columns(FORCE_NAMES)]
    f = f[np.all(np.isfinite(f), axis=1)]
    return np.linalg.norm(f, axis=1), ep.meta


def test_virtual_time_free_bending_reads_zero_at_rest_only_when_tared(tmp_path):
    base = ("--emulate", "--virtual-time", "--scenario", "osc-free", "--samples", "100", "--quiet")
    assert collect(*base, "--out", tmp_path / "tared").returncode == 0
    assert collect(*base, "--no-tare", "--out", tmp_path / "raw").returncode == 0
    tared, meta = force_magnitude(tmp_path / "tared")
    raw, raw_meta = force_magnitude(tmp_path / "raw")
    assert len(tared) > 90 and len(raw) > 90
    assert meta["tare"]["applied"] and meta["tare"]["method"] == "rdt_bias"
    assert raw_meta["tare"] == {"applied": False, "reason": "--no-tare"}
    # Free bending touches nothing: untared, the power-up offset (about 5 N); tared, noise around 0.
    assert np.all(np.abs(raw - 5.0) < 0.5), raw.min()
    assert np.all(tared < NOISE_BOUND_N), tared.max()


def test_real_time_tare_vents_waits_for_still_pressure_and_records_the_offset_removed(tmp_path):
    out = collect("--emulate", "--scenario", "osc-free", "--samples", "15", "--out", tmp_path / "ds", "--quiet")
    assert out.returncode == 0, out.stderr
    tared, meta = force_magnitude(tmp_path / "ds")
    tare = meta["tare"]
    assert tare["applied"] and tare["method"] == "rdt_bias"
    assert abs(np.linalg.norm(tare["force_before_n"]) - 5.0) < 0.5, tare
    assert np.linalg.norm(tare["force_after_n"]) < NOISE_BOUND_N, tare
    assert all(abs(p) < 3.0 for p in tare["pressure_at_rest_kpa"])  # vented: about 0 kPa gauge (reference noise ~1 kPa)
    assert len(tared) >= 14 and np.all(tared < NOISE_BOUND_N), tared.max()


def help_codes() -> dict[int, str]:
    """The exit codes the --help text lists, with their text."""
    block = cli.__doc__.split("Exit codes:", 1)[1].split("\n\n", 1)[0]
    codes: dict[int, str] = {}
    for m in re.finditer(r"^\s{2}(\d+)\s+(.*(?:\n\s{5,}.*)*)", block, re.MULTILINE):
        codes[int(m.group(1))] = " ".join(m.group(2).split())
    for m in re.finditer(r",\s*(\d+) stopped by", block):
        codes[int(m.group(1))] = "stopped by signal"
    return codes


def test_every_exit_code_of_the_code_is_in_the_help_and_back():
    defined = {v for k, v in vars(cli).items() if k.startswith("EXIT_")}
    listed = help_codes()
    assert defined | {130, 143} == set(listed), (defined, listed)
    assert "reconnect" in listed[cli.EXIT_DISCONNECT]  # the reconnect path exits 5 too
    out = collect("--help")
    assert out.returncode == 0 and "Exit codes:" in out.stdout and "--no-tare" in out.stdout


def test_unexpected_error_exits_1_with_a_message_not_a_traceback(tmp_path):
    not_a_dir = tmp_path / "file"
    not_a_dir.write_text("x")
    out = collect(
        "--emulate", "--virtual-time", "--scenario", "osc-free", "--samples", "5", "--out", not_a_dir / "ds", "--quiet"
    )
    assert out.returncode == cli.EXIT_ERROR, out.stderr
    assert "psg-collect: error:" in out.stderr and "Traceback" not in out.stderr
    assert json.loads(out.stdout)["exit_code"] == cli.EXIT_ERROR


def test_a_recording_with_an_incomplete_episode_never_exits_0():
    complete = cli.EpisodeResult({"complete": True})
    cut = cli.EpisodeResult({"complete": False}, disconnected=True)
    ended = cli.EpisodeResult({"complete": False})
    assert cli.exit_code([complete, complete], None, False) == cli.EXIT_OK
    assert cli.exit_code([cut, complete], None, True) == cli.EXIT_DISCONNECT  # reconnected and went on
    assert cli.exit_code([ended], None, False) == cli.EXIT_ERROR  # the sampler stopped by itself
    assert cli.exit_code([cut], "SIGTERM", True) == 143
