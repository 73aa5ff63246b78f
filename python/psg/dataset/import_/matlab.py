"""MATLAB ``.mat`` files: v4-v7 through ``scipy.io.loadmat``, v7.3 (HDF5) through h5py.

Both give variables in MATLAB's own shape (an N x 3 x 6 array is ``(N, 3, 6)``). A v7.3
file is HDF5 with a 512-byte MATLAB header; MATLAB writes arrays column-major, so the
HDF5 dataset of an N x 3 x 6 array has shape ``(6, 3, N)`` and is transposed back here.
A scalar struct's fields become ``struct.field`` variables; cells, struct arrays, sparse
and complex arrays are listed as skipped. Plain HDF5 (``.h5``) datasets carry no
``MATLAB_class`` attribute and are taken as they are, not transposed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .errors import SourceFileError
from .recording import Recording

_NUMERIC_CLASSES = {"double", "single", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64"}


def read_mat(path: Path) -> Recording:
    import h5py

    if h5py.is_hdf5(path):
        return read_hdf5(path)
    if path.suffix.lower() != ".mat":
        raise SourceFileError(path, None, "not an HDF5 file")
    return read_mat_v5(path)


# --- v4-v7: scipy ----------------------------------------------------------------------------
def read_mat_v5(path: Path) -> Recording:
    import scipy.io

    try:
        mat = scipy.io.loadmat(path, squeeze_me=False, chars_as_strings=True, struct_as_record=True)
    # scipy reports a corrupt or truncated file with any of these (IndexError on a short header)
    except (
        ValueError,
        TypeError,
        OSError,
        NotImplementedError,
        IndexError,
        KeyError,
        EOFError,
        scipy.io.matlab.MatReadError,
    ) as e:
        raise SourceFileError(path, None, f"unreadable MATLAB file ({type(e).__name__}: {e})") from None
    rec = Recording(path, "mat-v5", {})
    for name, value in mat.items():
        if not name.startswith("__"):  # __header__, __version__, __globals__
            _walk_v5(rec, name, value)
    return rec


def _walk_v5(rec: Recording, name: str, value: Any) -> None:
    import scipy.sparse

    if scipy.sparse.issparse(value):
        rec.skipped[name] = f"sparse matrix {value.shape}: not supported, store it full"
    elif not isinstance(value, np.ndarray):
        rec.skipped[name] = f"{type(value).__name__}: not an array"
    elif value.dtype.names:  # a struct
        if value.size != 1:
            rec.skipped[name] = f"struct array {value.shape}: only a 1x1 struct's fields can be imported"
            return
        for fld in value.dtype.names:
            _walk_v5(rec, f"{name}.{fld}", value[fld].flat[0])
    elif value.dtype.kind == "O":
        rec.skipped[name] = f"cell array {value.shape}: not numeric"
    elif value.dtype.kind == "c":
        rec.skipped[name] = f"complex array {value.shape}: not supported"
    elif value.dtype.kind in "biuf":
        rec.variables[name] = value
    elif value.dtype.kind == "U":  # a char array: one string per row
        rec.variables[name] = value.astype(str)
    else:
        rec.skipped[name] = f"dtype {value.dtype}: not numeric"


# --- v7.3: HDF5 --------------------------------------------------------------------------------
def read_hdf5(path: Path) -> Recording:
    import h5py

    fmt = "mat-v7.3" if path.suffix.lower() == ".mat" else "hdf5"
    rec = Recording(path, fmt, {})
    try:
        with h5py.File(path, "r") as f:
            for name, obj in f.items():
                if not name.startswith("#"):  # "#refs#" holds cell contents, "#subsystem#" objects
                    _walk_h5(rec, name, obj)
    except OSError as e:
        raise SourceFileError(path, None, f"unreadable HDF5 / MATLAB v7.3 file ({e})") from None
    return rec


def _matlab_class(obj: Any) -> str | None:
    cls = obj.attrs.get("MATLAB_class")
    if cls is None:
        return None
    return cls.decode() if isinstance(cls, (bytes, np.bytes_)) else str(cls)


def _walk_h5(rec: Recording, name: str, obj: Any) -> None:
    import h5py

    cls = _matlab_class(obj)
    if isinstance(obj, h5py.Group):
        if "MATLAB_sparse" in obj.attrs:
            rec.skipped[name] = "sparse matrix: not supported, store it full"
        elif cls in (None, "struct"):  # a 1x1 struct (or a plain HDF5 group): its fields
            for key, child in obj.items():
                _walk_h5(rec, f"{name}.{key}", child)
        else:
            rec.skipped[name] = f"MATLAB {cls} object: not an array"
        return
    if not isinstance(obj, h5py.Dataset):  # pragma: no cover - soft links and the like
        rec.skipped[name] = "not a dataset"
        return
    if obj.attrs.get("MATLAB_empty", 0):
        rec.skipped[name] = "empty array"
        return
    if h5py.check_dtype(ref=obj.dtype) is not None or cls == "cell":
        rec.skipped[name] = f"cell or struct array {tuple(reversed(obj.shape))}: not numeric"
        return
    if obj.dtype.names:  # MATLAB stores complex as a compound (real, imag)
        rec.skipped[name] = f"complex array {tuple(reversed(obj.shape))}: not supported"
        return
    data = np.asarray(obj[()])
    if cls is not None:
        data = data.T  # column-major MATLAB dims -> MATLAB's own shape
    if cls == "char":
        rec.variables[name] = np.asarray(["".join(map(chr, row)) for row in np.atleast_2d(data)], dtype=str)
    elif cls == "logical":
        rec.variables[name] = data.astype(bool)
    elif cls is None or cls in _NUMERIC_CLASSES:
        if data.dtype.kind in "biuf":
            rec.variables[name] = data
        else:
            rec.skipped[name] = f"dtype {data.dtype}: not numeric"
    else:
        rec.skipped[name] = f"MATLAB class {cls}: not numeric"
