"""The emulated rig from Python: :mod:`psg.sim.runner` runs it (``python -m psg.sim``),
:mod:`psg.sim.fit` fits its plant to a recording (``python -m psg.sim fit``)."""

from psg.sim.runner import collect_args, main, parse_args, run_virtual

__all__ = ["collect_args", "main", "parse_args", "run_virtual"]
