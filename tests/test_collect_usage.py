"""psg-collect's usage errors: each bad argument exits 2 with a message naming it, and
nothing is written (the --out directory does not appear). Validation happens once, in
``CollectConfig``, before any port, emulator or dataset is opened."""

from __future__ import annotations

import pytest

from psg.collect.cli import main, parse_config

BASE = ["--emulate", "--virtual-time", "--scenario", "osc-free"]


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--duration", "0.01"], "--duration 0.01 s at --rate 10 Hz"),  # less than one sample
        (["--duration", "0"], "--duration"),
        (["--duration", "-5"], "--duration"),
        (["--duration", "nan"], "'nan' is not a finite number"),
        (["--duration", "inf"], "'inf' is not a finite number"),
        (["--samples", "0"], "--samples must be at least 1"),
        (["--rate", "nan"], "'nan' is not a finite number"),
        (["--rate", "0"], "--rate must be in"),
        (["--rate", "5000"], "--rate must be in"),
        (["--samples", "5", "--rate", "0.5", "--duration", "1"], "not allowed with argument"),
        (["--samples", "5", "--max-pressure", "-1"], "--max-pressure must be positive"),
        (["--samples", "5", "--max-pressure", "inf"], "'inf' is not a finite number"),
        (["--samples", "5", "--duty-min", "0.9"], "--duty-min <= --duty-max"),
        (["--samples", "5", "--duty-max", "1.5"], "--duty-max <= 1"),
        (["--samples", "5", "--period-min", "0"], "--period-min"),
        (["--samples", "5", "--hold-min", "9"], "--hold-min <= --hold-max"),
        (["--samples", "5", "--reconnect-timeout", "-1"], "--reconnect-timeout"),
        (["--samples", "5", "--seed", "-1"], "--seed must be in"),
        (["--samples", "5", "--calibration", "no-such.toml"], "--calibration no-such.toml: no such file"),
    ],
)
def test_bad_argument_exits_2_names_it_and_writes_nothing(tmp_path, capsys, extra, words):
    out = tmp_path / "ds"
    with pytest.raises(SystemExit) as exc:
        main([*BASE, *extra, "--out", str(out)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert words in err, err
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_virtual_time_without_emulate_is_a_usage_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--port", "/dev/null", "--virtual-time", "--scenario", "osc-free", "--out", str(tmp_path / "ds")])
    assert exc.value.code == 2
    assert "--virtual-time needs --emulate" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_out_that_is_a_file_is_a_usage_error_and_the_file_is_kept(tmp_path, capsys):
    f = tmp_path / "notes.txt"
    f.write_text("keep me")
    with pytest.raises(SystemExit) as exc:
        main([*BASE, "--samples", "5", "--out", str(f)])
    assert exc.value.code == 2
    assert "exists and is not a directory" in capsys.readouterr().err
    assert f.read_text() == "keep me"


def test_config_resolves_duration_and_all_scenarios(tmp_path):
    cfg = parse_config(["--emulate", "--scenario", "all", "--duration", "2.5", "--rate", "4", "--out", str(tmp_path)])
    assert cfg.samples == 10 and cfg.rate == 4.0
    assert cfg.scenarios == ("osc-free", "osc-tip", "rand-free", "rand-tip")
    assert parse_config([*BASE, "--out", str(tmp_path)]).samples == 12000  # the paper's default


def test_refused_tcp_port_exits_3_with_a_listener_hint_and_writes_nothing(tmp_path, capsys):
    import socket

    with socket.socket() as s:  # a port that nobody listens on once this closes
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "ds"
    code = main(
        [
            "--port",
            f"socket://127.0.0.1:{port}",
            "--loadcell",
            "none",
            "--mocap",
            "none",
            "--scenario",
            "osc-free",
            "--samples",
            "5",
            "--quiet",
            "--out",
            str(out),
        ]
    )
    err = capsys.readouterr().err
    assert code == 3
    assert "connection refused" in err and "port scanners" not in err and "plugged" not in err, err
    assert not out.exists()
