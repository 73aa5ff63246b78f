"""``python -m psg.bench sampler --json`` prints one JSON object with the documented keys."""

from __future__ import annotations

import json

from psg.bench import sampler as bench


def test_sampler_bench_json(capsys):
    assert bench.main(["--rate", "200", "--seconds", "0.3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("p50_ms", "p99_ms", "max_ms", "overruns", "drift_ms", "dropped_rows"):
        assert key in out
    assert out["rows"] + out["overruns"] >= 50  # ~60 ticks in 0.3 s at 200 Hz
    assert out["max_ms"] >= out["p99_ms"] >= out["p50_ms"] >= 0
    # Timing quality (p99, drift) is the benchmark's figure to report, not a pass/fail test on a
    # shared machine: here only its form is checked.
    assert isinstance(out["drift_ms"], float) and out["drift_ms"] == out["drift_ms"]
