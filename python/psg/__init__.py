"""psg: data-driven modelling of pneumatic soft grippers.

The native bridge lives in the private module :mod:`psg._psg_io` (Rust, PyO3).
"""
from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("psg")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
