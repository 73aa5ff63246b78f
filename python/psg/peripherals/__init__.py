"""Clients of the rig's external instruments that run in Python.

The RDT load cell and the NatNet mocap are read by Rust sources
(``rdt://`` / ``natnet://`` URLs of the sampler); the Net F/T CAN path goes
through python-can, so it lives here: :class:`CanLoadCell`.
"""
from psg.peripherals.can_loadcell import CanLoadCell, CanLoadCellConfig, LoadCellSample

__all__ = ["CanLoadCell", "CanLoadCellConfig", "LoadCellSample"]
