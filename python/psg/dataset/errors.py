"""Typed errors of the dataset layer. Each names the file (and field) at fault."""

from __future__ import annotations

from pathlib import Path

from psg import PsgError


class DatasetError(PsgError):
    """Base class of every dataset error."""


class DatasetFormatError(DatasetError, ValueError):
    """A dataset file does not parse or a field is wrong: names the file and the field."""

    def __init__(self, path: str | Path, field: str | None, message: str) -> None:
        self.path = str(path)
        self.field = field
        where = f"{self.path}" + (f": field {field!r}" if field else "")
        super().__init__(f"{where}: {message}")


class DatasetExistsError(DatasetError, FileExistsError):
    """The output directory already holds a dataset and ``resume`` was not asked for."""


class DatasetMismatchError(DatasetError, ValueError):
    """``--resume`` on a dataset recorded with another fps, layout or calibration."""


class DatasetLockedError(DatasetError, BlockingIOError):
    """Another live process is recording into (or recovering) this dataset."""
