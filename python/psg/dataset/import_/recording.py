"""One source file's variables as read, before any mapping onto the dataset's features.

Its own module so that every reader (``readers``, ``matlab``) builds one without importing another.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class Recording:
    path: Path
    format: str  # "csv", "parquet", "npy", "npz", "mat-v5", "mat-v7.3", "hdf5"
    variables: dict[str, np.ndarray]  # name -> numeric, bool or str array
    skipped: dict[str, str] = field(default_factory=dict)  # name -> why it cannot be used

    def describe(self) -> dict[str, str]:
        """Every variable with its shape (and why it is unusable, if so), for error messages."""
        out = {n: _describe(a) for n, a in sorted(self.variables.items())}
        out.update({n: f"({why})" for n, why in sorted(self.skipped.items())})
        return out

    def sha256(self) -> str:
        h = hashlib.sha256()
        with open(self.path, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
        return h.hexdigest()


def _describe(a: np.ndarray) -> str:
    shape = "(" + ", ".join(str(d) for d in a.shape) + ("," if a.ndim == 1 else "") + ")"
    return f"{shape} text" if a.dtype.kind in "US" else shape
