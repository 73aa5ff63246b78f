"""argparse ``type=`` callables that refuse values which parse but mean nothing (nan, inf, 0 windows).

argparse turns their ``ArgumentTypeError`` into ``PROG: error: argument --FLAG: MESSAGE`` and exit 2,
before the tool opens or writes anything.
"""

from __future__ import annotations

import argparse
import math


def finite_float(text: str) -> float:
    """A finite number: ``float("nan")`` and ``float("inf")`` parse, but no duration or rate is either."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1 (a count of windows, runs, iterations)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value
