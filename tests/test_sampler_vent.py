"""A vent is latched on the sampler thread: a duty schedule running there (virtual time,
``psg._psg_io.virtual_sampler``) can never re-pressurise the gripper after ``vent()``;
only an explicit ``set_duty`` commands duties again. Through the full byte path:
firmware SAMPLE frames over the in-memory transport, every wait on the sampler's rows."""

from __future__ import annotations

import numpy as np

from _sampler_util import rows_until
from psg._psg_io import ROW_FLAGS, virtual_sampler

SAMPLER_VENTED = ROW_FLAGS["VENTED"]


def test_vent_beats_the_schedule_and_set_duty_lifts_the_latch() -> None:
    # Every tick the schedule commands 0.4 (row i at tick i - 1): the vent must still hold.
    sampler = virtual_sampler(np.full((1_000_000, 3), 0.4), hold_ticks=1, loadcell=False, mocap=False)
    cols = list(sampler.columns)
    duty = [cols.index(f"psoc.duty{c}") for c in range(3)]  # applied, as the device reports it
    cmd = [cols.index(f"psoc.cmd_duty{c}") for c in range(3)]  # what the host last sent
    sampler.start()
    try:
        before = rows_until(sampler, lambda r: (r["values"][:, duty] > 0.39).all(axis=1).any())
        assert sampler.stats()["controller_active"] is True
        sampler.vent()
        # Rows after the vent went out: the host's commanded duty drops to 0.
        vented = rows_until(sampler, lambda r: (r["values"][:, cmd] == 0).all(axis=1)[-1] and len(r["tick"]) > 100)
        stats = sampler.stats()
        assert stats["vent_latched"] == "requested" and stats["controller_active"] is False
        sampler.set_duty([0.2, 0.2, 0.2])
        resumed = rows_until(sampler, lambda r: (np.abs(r["values"][:, duty] - 0.2) < 1e-4).all(axis=1).any())
        assert sampler.stats()["vent_latched"] is None
        assert sampler.stats()["controller_active"] is False  # the schedule stays off
    finally:
        sampler.stop()

    assert (before["values"][-1, cmd] > 0.39).all()
    first = int(np.argmax((vented["values"][:, cmd] == 0).all(axis=1)))
    after = vented["values"][first:]
    assert (after[:, cmd] == 0).all(), "the schedule commanded again after the vent"
    # The device applies the vent with its next sample; from then on it never re-pressurises.
    applied = after[2:, duty]
    assert (applied == 0).all(), f"applied duty rose again after the vent: max {applied.max()}"
    assert (vented["flags"][first + 2 :] & SAMPLER_VENTED != 0).all()
    # After set_duty: the user's 0.2, never the schedule's 0.4.
    assert (resumed["values"][:, duty] < 0.2 + 1e-4).all()
