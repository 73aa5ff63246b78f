"""The native kernels of ``psg._psg_io``, where this build has them."""

from __future__ import annotations

import functools
from types import ModuleType


@functools.cache
def native_kernels(name: str) -> ModuleType | None:
    """psg._psg_io if it is built and has the function ``name`` (an older build may not), else None."""
    try:
        from psg import _psg_io
    except ImportError:
        return None
    return _psg_io if hasattr(_psg_io, name) else None
