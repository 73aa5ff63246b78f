"""The torch CPU thread count for one block of work, put back afterwards.

Training, the experiments and the post-hoc metrics each run with their own thread count; a
library call must leave the process as it found it, even when the block raises.
"""

from __future__ import annotations

import contextlib
from typing import Iterator

import torch


@contextlib.contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """Run the block with ``n`` torch CPU threads (``None`` or 0: keep the current setting) and
    restore the caller's setting when it ends."""
    previous = torch.get_num_threads()
    if n:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(previous)
