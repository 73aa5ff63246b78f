"""The plant's wear across episodes (docs/emulator.md): one ``PlantState`` handed to each
episode's virtual-time rig carries the fingers' contact wear, so the same duties press
less hard in a later episode; ``reset()`` and ``wear.carry_across_episodes = false``
give fresh fingers; a seed still fixes every value."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from psg._psg_io import PlantState
from psg.sim import run_virtual

# Wear on a scale of seconds, so that a 30 s episode shows what a real rig shows in minutes.
FAST_WEAR = """
[wear]
slip_max_mm = 12.0
slip_tau_s = 60.0
softening_tau_s = 20.0
flex_drift_tau_s = 60.0
"""
DUTIES = np.full((1, 3), 0.7)


def _config(tmp_path: Path, extra: str = "") -> Path:
    path = tmp_path / "fast_wear.toml"
    path.write_text(FAST_WEAR.replace("[wear]", "[wear]\n" + extra))
    return path


def _episode(config: Path, state: PlantState | None) -> tuple[float, np.ndarray]:
    """Mean tared |F| over the episode's last 5 s, and every row's values."""
    r = run_virtual(DUTIES, config=config, seed=2, behaviour="tip", loadcell=True, hold_ticks=300, plant_state=state)
    cols = r["columns"]
    force = r["values"][:, [cols.index(f"loadcell.f{a}_n") for a in "xyz"]]
    return float(np.linalg.norm(force[-50:], axis=1).mean()), r["values"]


def test_the_wear_carries_to_the_next_episode_and_reset_forgets_it(tmp_path: Path) -> None:
    config = _config(tmp_path)
    state = PlantState()
    first, rows1 = _episode(config, state)
    after_first = state.exposure_s
    assert len(after_first) == 3 and min(after_first) > 0.0
    second, _ = _episode(config, state)
    assert min(np.subtract(state.exposure_s, after_first)) > 0.0, "the exposure keeps accruing"
    assert second < first - 0.5, f"a worn finger presses less hard at the same duty: {first:.2f} -> {second:.2f} N"
    state.reset()
    assert state.exposure_s == []
    again, rows3 = _episode(config, state)
    np.testing.assert_array_equal(rows3, rows1)  # fresh fingers and the same seed: the same episode
    assert again == first


def test_without_a_state_or_with_carry_off_every_episode_is_the_first(tmp_path: Path) -> None:
    config = _config(tmp_path)
    _, alone1 = _episode(config, None)
    _, alone2 = _episode(config, None)
    np.testing.assert_array_equal(alone1, alone2)
    off = _config(tmp_path, "carry_across_episodes = false")
    state = PlantState()
    _, a = _episode(off, state)
    _, b = _episode(off, state)
    np.testing.assert_array_equal(a, b)
    assert state.exposure_s == [], "nothing was carried"


def test_a_bad_wear_key_is_refused(tmp_path: Path) -> None:
    from psg._psg_io import ConfigError

    with pytest.raises(ConfigError, match="wear.softening_max"):
        run_virtual(DUTIES, config=_config(tmp_path, "softening_max = 1.5"), hold_ticks=5)
