"""Typed errors of the importer. All are :class:`~psg.dataset.DatasetFormatError`s: each
names the file (the map, or the recording) and the key or variable at fault."""

from __future__ import annotations

from pathlib import Path

from ..errors import DatasetFormatError


class MapError(DatasetFormatError):
    """The map file is wrong, or does not fit a recording.

    ``key`` is where in the map (``"dataset.fps"``, ``"feature#3.source"``);
    ``variables`` is what the recording really holds (name -> description), when a
    recording was involved, so the message can show it.
    """

    def __init__(
        self, path: str | Path, key: str | None, message: str, variables: dict[str, str] | None = None
    ) -> None:
        self.key = key
        self.variables = dict(variables or {})
        if variables is not None:
            listing = ", ".join(f"{n} {d}" for n, d in variables.items()) or "no variables"
            message = f"{message}; the file has: {listing}"
        super().__init__(path, key, message)


class SourceFileError(DatasetFormatError):
    """A recording cannot be read: unknown format, corrupt, or a variable of an unusable kind."""


class PickleRefusedError(SourceFileError):
    """The recording is (or holds) a Python pickle, which is never loaded."""
