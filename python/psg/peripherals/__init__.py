"""Clients of the rig's external instruments that run in Python.

The RDT load cell and the NatNet mocap are read by Rust sources
(``rdt://`` / ``natnet://`` URLs of the sampler); the Net F/T CAN path goes
through python-can, so it lives here: :class:`CanLoadCell`, and
:class:`CanLoadCellFeeder`, the thread that pushes its readings into a running sampler.
"""

from psg._psg_io import LOADCELL_CHANNELS  # the bridge's load-cell channels (psg_io loadcell)
from psg.peripherals.can_feed import CanLoadCellFeeder
from psg.peripherals.can_loadcell import CanLoadCell, CanLoadCellConfig, LoadCellSample

__all__ = ["LOADCELL_CHANNELS", "CanLoadCell", "CanLoadCellConfig", "CanLoadCellFeeder", "LoadCellSample"]
