"""The rules Rust defines once and Python reads (``psg._psg_io`` exports) agree with the Python
code built on them and with what the bridge really produces: a rule changed on one side fails
here. Real sampler columns come from a virtual-time rig through its real byte paths."""

from __future__ import annotations

import numpy as np
import pytest

from _sampler_util import rows_until
from psg import _psg_io as native
from psg.collect.mapping import RowMapper
from psg.collect.robots import ROBOTS, sampler_sources


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_python_layouts_have_exactly_the_features_rust_records(name: str) -> None:
    assert list(ROBOTS[name].layout.names) == native.feature_names(name)


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_every_feature_maps_onto_a_column_the_rigs_sampler_has(name: str) -> None:
    robot = ROBOTS[name]
    duties = np.full((2, robot.n_channels), 0.3)
    sampler = native.virtual_sampler(duties, robot=name)  # psoc, loadcell (RDT), mocap (NatNet)
    sources = sampler_sources(robot)
    assert len(sources) == robot.layout.n_features
    assert set(sources.values()) <= set(sampler.columns), sorted(set(sources.values()) - set(sampler.columns))
    mapper = RowMapper(robot.layout, list(sampler.columns), list(sampler.sources), sources, robot.n_channels)
    assert mapper.unmapped == []
    assert set(native.duty_columns(robot.n_channels)) <= set(sampler.columns), "the commanded duties are recorded"


def test_an_unknown_robot_is_a_config_error_naming_the_known_ones() -> None:
    with pytest.raises(native.ConfigError, match="psg, psf"):
        native.feature_names("octopus")


def test_row_flags_are_distinct_bits_below_the_source_bits() -> None:
    masks = {k: v for k, v in native.ROW_FLAGS.items() if k != "STALE_SOURCE_BASE"}
    assert all(v and v & (v - 1) == 0 for v in masks.values()), "one bit each"
    assert len(set(masks.values())) == len(masks)
    assert max(masks.values()) < 1 << native.ROW_FLAGS["STALE_SOURCE_BASE"]


def test_the_vent_bit_python_reads_is_the_one_the_sampler_sets() -> None:
    from psg.collect.mapping import SAMPLER_VENTED

    # A schedule far longer than the test reads: virtual time runs fast, and a short one
    # can end (and the sampler stop) before vent() is called.
    sampler = native.virtual_sampler(np.full((1_000_000, 3), 0.3), loadcell=False, mocap=False)
    with sampler:
        # tick 0 is read vented; the schedule's duties follow
        before = rows_until(sampler, lambda r: not r["flags"][-1] & SAMPLER_VENTED)["flags"]
        sampler.vent()
        flags = rows_until(sampler, lambda r: r["flags"][-1] & SAMPLER_VENTED)["flags"]
    assert len(before) and not before[-1] & SAMPLER_VENTED, "rows under the schedule do not carry the bit"
    assert len(flags) and flags[-1] & SAMPLER_VENTED, "rows after vent() carry the vented bit"


def test_the_load_cell_channels_are_the_rdt_sources_columns() -> None:
    sampler = native.virtual_sampler(np.full((2, 3), 0.3), mocap=False)
    assert [c for c in sampler.columns if c.startswith("loadcell.")] == [
        f"loadcell.{c}" for c in native.LOADCELL_CHANNELS
    ]


def test_the_can_decoder_applies_the_status_rule() -> None:
    import struct

    decoder = native.NetFtCanDecoder(0x100)

    def sample(status: int, counter: int) -> dict:
        assert decoder.feed(0x105, struct.pack("<4h", 0, 0, 0, 0)) is None
        got = decoder.feed(0x106, struct.pack("<4h", 0, 0, status, counter))
        assert got is not None
        return got

    ok, over, err = sample(0, 1), sample(0x4000, 2), sample(0x0001, 3)
    assert (ok["overload"], ok["status_error"]) == (False, False)
    assert (over["overload"], over["status_error"]) == (True, False)
    assert (err["overload"], err["status_error"]) == (False, True)
