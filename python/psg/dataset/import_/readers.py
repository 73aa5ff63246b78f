"""Reading a recording into named arrays: CSV, Parquet, NumPy, MATLAB (see :mod:`.matlab`).

Every reader returns a :class:`Recording`: ``variables`` maps a name to an array whose
axis 0 usually runs over samples (a CSV/Parquet column is one ``(N,)`` variable; a
fixed-length list column is ``(N, k)``), and ``skipped`` lists what the file holds but
cannot be imported (cell arrays, structs of several elements, ...), so that an error can
show the whole file.

Pickles are never loaded: unpickling runs whatever code the file names. ``.npy``/``.npz``
are read with ``allow_pickle=False``, so an object array is refused, not unpickled.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from .errors import PickleRefusedError, SourceFileError
from .recording import Recording

PICKLE_SUFFIXES = (".pkl", ".pickle", ".joblib", ".dill")  # all of them unpickle on load
PICKLE_WHY = "unpickling can execute arbitrary code, so psg never loads pickles; save the arrays as .npz, .parquet, .csv or .mat instead"
NPY_ARRAY_NAME = "array"  # the variable name of a .npy file's one (unstructured) array


def read_recording(path: str | Path) -> Recording:
    """Read ``path`` by its suffix; ``SourceFileError`` (or ``PickleRefusedError``) if it cannot be."""
    path = Path(path)
    return reader_for(path)(path)


def _refuse_pickle(path: Path, head: bytes) -> None:
    """``PickleRefusedError`` if the file's first two bytes are a pickle's (protocol 2 to 5)."""
    if head[:1] == b"\x80" and head[1:2] and head[1:2] in b"\x02\x03\x04\x05":
        raise PickleRefusedError(path, None, f"this looks like a pickle (protocol {head[1]}): {PICKLE_WHY}")


def reader_for(path: Path) -> Callable[[Path], Recording]:
    """The reader of ``path`` (cheap: looks at the suffix and, for an unknown one, two bytes)."""
    suffix = path.suffix.lower()
    if suffix in PICKLE_SUFFIXES:
        raise PickleRefusedError(path, None, f"refusing to load a pickle: {PICKLE_WHY}")
    if not path.is_file():
        raise SourceFileError(path, None, "no such file")
    readers = {".csv": read_csv, ".parquet": read_parquet, ".pq": read_parquet, ".npy": read_npy, ".npz": read_npz}
    if suffix in readers:
        return readers[suffix]
    if suffix in (".mat", ".h5", ".hdf5"):
        from .matlab import read_mat

        return read_mat
    with open(path, "rb") as f:
        _refuse_pickle(path, f.read(2))
    raise SourceFileError(
        path, None, f"unsupported format {suffix or '(no suffix)'!r}: use .csv, .parquet, .npy, .npz or .mat"
    )


# --- tabular: CSV and Parquet --------------------------------------------------------------
def read_csv(path: Path) -> Recording:
    """A CSV with a header row; each column is a variable; an empty cell is a missing value (NaN)."""
    check_text(path)
    return _read_table(path, "csv", pacsv.read_csv)


def check_text(path: Path, probe: int = 1 << 16) -> None:
    """``SourceFileError`` naming the file if its first bytes are not UTF-8 text (a binary file named .csv)."""
    try:
        with open(path, "rb") as f:
            head = f.read(probe)
    except OSError as e:
        raise SourceFileError(path, None, f"cannot read ({e.strerror or e})") from None
    try:
        head.decode("utf-8")
    except UnicodeDecodeError as e:
        if e.start < len(head) - 3:  # not just a multi-byte character cut at the probe's end
            raise SourceFileError(
                path,
                None,
                f"not a text CSV file: byte {head[e.start]:#04x} at offset {e.start} "
                "is not UTF-8 (is it a binary file?)",
            ) from None
    if b"\x00" in head:
        raise SourceFileError(
            path, None, f"not a text CSV file: a NUL byte at offset {head.index(0)} (is it a binary file?)"
        )


def read_parquet(path: Path) -> Recording:
    return _read_table(path, "parquet", pq.read_table)


def _read_table(path: Path, fmt: str, read: Callable[[Path], pa.Table]) -> Recording:
    try:
        table = read(path)
    except (pa.ArrowException, OSError) as e:
        raise SourceFileError(path, None, f"unreadable {fmt} file ({e})") from None
    return _from_table(path, fmt, table)


def _from_table(path: Path, fmt: str, table: pa.Table) -> Recording:
    rec = Recording(path, fmt, {})
    for name in table.column_names:
        col = table.column(name).combine_chunks()
        t = col.type
        if pa.types.is_integer(t) or pa.types.is_floating(t) or pa.types.is_boolean(t) or pa.types.is_null(t):
            rec.variables[name] = col.cast(pa.float64()).to_numpy(zero_copy_only=False)  # null -> NaN
        elif pa.types.is_string(t) or pa.types.is_large_string(t):
            rec.variables[name] = np.asarray(col.fill_null("").to_pylist(), dtype=str)
        elif pa.types.is_list(t) or pa.types.is_large_list(t) or pa.types.is_fixed_size_list(t):
            arr = _list_column(col)
            if arr is None:
                rec.skipped[name] = f"list column of type {t}: needs equal-length numeric lists"
            else:
                rec.variables[name] = arr
        else:
            rec.skipped[name] = f"column of type {t}: not numeric"
    return rec


def _list_column(col: pa.Array) -> np.ndarray | None:
    """A list column whose rows are numeric lists of one length, as an (N, k) array."""
    if not (pa.types.is_integer(col.type.value_type) or pa.types.is_floating(col.type.value_type)) or col.null_count:
        return None
    lengths = np.asarray(pc.list_value_length(col).to_numpy(zero_copy_only=False))
    if len(lengths) == 0 or (lengths != lengths[0]).any():
        return None
    values = pc.list_flatten(col).cast(pa.float64()).to_numpy(zero_copy_only=False)
    return values.reshape(len(col), int(lengths[0]))


# --- NumPy -----------------------------------------------------------------------------
def read_npy(path: Path) -> Recording:
    """One array, variable ``array``; a structured array gives one variable per field."""
    arr = load_npy(path)
    if not isinstance(arr, np.ndarray):  # pragma: no cover - np.load of a .npy is an array
        raise SourceFileError(path, None, "not a .npy array")
    rec = Recording(path, "npy", {})
    if arr.dtype.names:
        for name in arr.dtype.names:
            _add_numpy(rec, name, arr[name])
    else:
        _add_numpy(rec, NPY_ARRAY_NAME, arr)
    return rec


def read_npz(path: Path) -> Recording:
    rec = Recording(path, "npz", {})
    try:
        with np.load(path, allow_pickle=False) as z:
            for name in z.files:
                try:
                    arr = z[name]
                except ValueError as e:
                    if "allow_pickle" in str(e):
                        raise PickleRefusedError(
                            path, name, f"holds an object array, which only unpickling could load: {PICKLE_WHY}"
                        ) from None
                    raise
                _add_numpy(rec, name, arr)
    except (OSError, ValueError, EOFError) as e:
        if isinstance(e, PickleRefusedError):
            raise
        raise SourceFileError(path, None, f"unreadable .npz ({e})") from None
    return rec


NPY_MAGIC = b"\x93NUMPY"  # the first bytes of every .npy file


def load_npy(path: Path, mmap_mode: str | None = None) -> np.ndarray:
    """The array of a ``.npy`` file, never unpickled; ``SourceFileError`` (naming the file) if it is not
    a NumPy file, ``PickleRefusedError`` if it holds Python objects. (numpy's own message for both
    suggests ``allow_pickle=True``, which would run whatever code the file names.)"""
    try:
        with open(path, "rb") as f:
            head = f.read(len(NPY_MAGIC))
    except OSError as e:
        raise SourceFileError(path, None, f"cannot read ({e.strerror or e})") from None
    if head != NPY_MAGIC:
        _refuse_pickle(path, head)  # a pickle named .npy: say so
        raise SourceFileError(
            path, None, "not a NumPy .npy file (it does not start with the .npy header); save the array with numpy.save"
        )
    try:
        return np.load(path, allow_pickle=False, mmap_mode=mmap_mode)
    except ValueError as e:
        if "allow_pickle" in str(e) or "pickled" in str(e):
            raise PickleRefusedError(path, None, f"holds Python objects (an object array): {PICKLE_WHY}") from None
        raise SourceFileError(path, None, f"unreadable .npy ({e})") from None
    except (OSError, EOFError) as e:
        raise SourceFileError(path, None, f"unreadable .npy ({e})") from None


def _add_numpy(rec: Recording, name: str, arr: np.ndarray) -> None:
    if arr.dtype.kind in "biuf":
        rec.variables[name] = arr
    elif arr.dtype.kind in "US":
        rec.variables[name] = arr.astype(str)
    else:
        rec.skipped[name] = f"dtype {arr.dtype}: not numeric"
