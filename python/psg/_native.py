"""Access to the native extension :mod:`psg._psg_io` from code that can live without it.

Training, generation, evaluation, data loading and the metrics are pure Python + torch, so they run
from a plain source tree (``PYTHONPATH=python``) on a machine without Rust, e.g. a rented GPU box.
Only the rig bridge, the sampler, the emulator and DTW need the extension; they import it where they
use it, inside :func:`needs_native`, so a missing or stale build names what to do instead of a bare
``ModuleNotFoundError``::

    with needs_native("random guided warping (DTW)"):
        from psg._psg_io import dtw_batch
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Iterator

from psg import PsgError

NATIVE_MODULE = "psg._psg_io"
INSTALL_HINT = (
    "build it from the source tree with `pip install -e .` or `make dev` (both need a Rust toolchain; see README.md)"
)


class NativeModuleMissing(PsgError, ImportError):
    """Something that needs the native extension psg._psg_io was used where it is absent or stale."""


def _about_native(exc: ImportError) -> bool:
    """True when ``exc`` is the native module failing to import, not some other missing package."""
    if exc.name == NATIVE_MODULE:
        return True
    return exc.name == "psg" and "_psg_io" in str(exc)  # `from psg import _psg_io`


def native_available() -> bool:
    """Whether psg._psg_io imports here (without raising)."""
    try:
        import psg._psg_io  # noqa: F401
    except ImportError:
        return False
    return True


@contextmanager
def needs_native(what: str) -> Iterator[None]:
    """Turn a failed import of psg._psg_io inside the block into :class:`NativeModuleMissing`."""
    try:
        yield
    except ImportError as exc:
        if not _about_native(exc) or isinstance(exc, NativeModuleMissing):
            raise
        import sys

        if sys.modules.get(NATIVE_MODULE) is not None:  # the module loaded, but lacks a name: an old build
            raise NativeModuleMissing(
                f"{what} needs a newer build of the native extension {NATIVE_MODULE} than the one installed "
                f"({exc}); rebuild it: {INSTALL_HINT}",
                name=NATIVE_MODULE,
            ) from None
        raise NativeModuleMissing(
            f"{what} needs the native extension {NATIVE_MODULE}, which is not available here ({exc}); "
            f"{INSTALL_HINT}. Training, generation, evaluation and the metrics do not need it.",
            name=NATIVE_MODULE,
        ) from None
