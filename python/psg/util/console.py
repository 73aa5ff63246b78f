"""The rich console every psg command prints tables through."""

from __future__ import annotations

import sys
from typing import Any

PIPE_WIDTH = 1000  # columns when stdout is not a terminal: lines are never wrapped mid-list for a pipe or file


def console(**kwargs: Any) -> Any:
    """A ``rich.console.Console``: the terminal's width on a tty; piped, wide enough that nothing wraps
    (rich would otherwise assume 80 columns and break lists and table cells across lines)."""
    from rich.console import Console

    if not sys.stdout.isatty():
        kwargs.setdefault("width", PIPE_WIDTH)
    return Console(**kwargs)


def print_table(table: Any, **kwargs: Any) -> None:
    """Print a rich ``Table`` through :func:`console`, at least as wide as its title: rich wraps a title
    to the table's width, which breaks a long title over lines even on a wide console."""
    from rich.cells import cell_len

    if table.title is not None:
        table.min_width = max(table.min_width or 0, cell_len(str(table.title)))
    console(**kwargs).print(table)
