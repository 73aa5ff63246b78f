"""Virtual time through the full byte path (firmware frames -> in-memory
transport -> host PsocLink + sampler): exact replay under a seed, realistic
signals, Tip Contact force, bad arguments refused."""

from __future__ import annotations

import numpy as np
import pytest

from psg._psg_io import ConfigError, SafetyError, default_config_toml, plant_run
from psg.sim import run_virtual

STAIRS = np.repeat(np.array([[0.5], [0.6], [0.7], [0.78]]), 3, axis=1)


def test_same_seed_same_rows_and_another_seed_differs() -> None:
    a = run_virtual(STAIRS, seed=3, hold_ticks=20)
    b = run_virtual(STAIRS, seed=3, hold_ticks=20)
    c = run_virtual(STAIRS, seed=4, hold_ticks=20)
    assert a["values"].shape == (80, len(a["columns"]))
    np.testing.assert_array_equal(a["values"], b["values"])
    np.testing.assert_array_equal(a["device_time_us"], b["device_time_us"])
    assert not np.array_equal(a["values"], c["values"])
    assert a["overruns"] == 0 and list(a["tick"]) == list(range(80))


def test_signals_in_realistic_ranges() -> None:
    r = run_virtual(STAIRS, seed=1, hold_ticks=30)
    cols = r["columns"]
    v = r["values"]
    pressure = v[:, [cols.index(f"psoc.pressure{c}_kpa") for c in range(3)]]
    flex = v[:, [cols.index(f"psoc.flex{c}_v") for c in range(3)]]
    assert pressure.min() > -10 and pressure.max() < 300
    assert 180 < pressure[-5:].mean() < 210, "78 % of 250 kPa, less fabrication spread"
    assert 1.3 < flex.min() and flex.max() < 4.5
    assert flex[-1].mean() < flex[0].mean() - 1.0, "the flex divider voltage falls as the fingers bend"


def test_psf_single_finger() -> None:
    r = run_virtual(np.array([[0.6]]), robot="psf", hold_ticks=20)
    assert [c for c in r["columns"] if c.startswith("psoc.pressure")] == ["psoc.pressure0_kpa"]


def test_bad_arguments_are_refused_before_running() -> None:
    with pytest.raises(ConfigError, match="expected \\(m >= 1, 3\\)"):
        run_virtual(np.zeros((4, 2)))
    with pytest.raises(SafetyError, match="duties\\[1\\]"):
        run_virtual(np.array([[0.1] * 3, [1.5] * 3]))
    with pytest.raises(ConfigError, match="faults.stall_s"):
        run_virtual(STAIRS, faults={"stall_s": -1})
    with pytest.raises(ConfigError, match="behaviour"):
        run_virtual(STAIRS, behaviour="squeeze")


def test_plant_alone_and_default_config() -> None:
    assert plant_run(2000) == pytest.approx(2.0)
    text = default_config_toml()
    assert "[regulator]" in text and "tau_s = 0.2" in text
