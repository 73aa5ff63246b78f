"""psg: data-driven modelling of pneumatic soft grippers.

The native bridge lives in the private module :mod:`psg._psg_io` (Rust, PyO3).
"""

from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version

try:
    __version__ = _version("psg")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+unknown"


class PsgError(Exception):
    """Base class of every error raised by psg: the native bridge's (``psg._psg_io.PsgError`` is
    this class) and every Python layer's. Each subclass keeps the built-in base its callers
    catch (``DatasetFormatError`` is also a ``ValueError``, ``DeviceTimeout`` a ``TimeoutError``)."""


__all__ = ["PsgError", "__version__"]
