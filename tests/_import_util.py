"""Helpers for the import tests: small PSF/PSC-shaped recordings in every format, written here.

No third-party data: the arrays are seeded noise plus a column code (``100 * column``)
so that a swapped or transposed axis shows up as a wrong value, never as a pass.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import h5py
import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import scipy.io

from _dataset_util import dataset_cli

ROOT = Path(__file__).resolve().parents[1]
PSF_MAP = ROOT / "docs" / "examples" / "psf.toml"
PSC_MAP = ROOT / "docs" / "examples" / "psc.toml"
PSF_SCENARIOS = ("osc_free", "osc_tip", "rand_free", "rand_tip")


def _coded(rng: np.random.Generator, shape: tuple[int, ...], base: float) -> np.ndarray:
    """Noise plus a distinct code per position of the per-sample axes."""
    codes = np.arange(int(np.prod(shape[1:]))).reshape(shape[1:]) * 100.0 + base
    return rng.normal(size=shape) + codes


def psf_arrays(n: int = 40, seed: int = 0) -> dict[str, np.ndarray]:
    """A single-finger recording as MATLAB holds it: Flex, Pressure, Force N x 1; X/Y_markers N x 8."""
    rng = np.random.default_rng(seed)
    return {
        "Flex": _coded(rng, (n, 1), 1.0),
        "Pressure": _coded(rng, (n, 1), 2.0),
        "Force": _coded(rng, (n, 1), 3.0),
        "X_markers": _coded(rng, (n, 8), 0.01),  # metres, as the example map assumes
        "Y_markers": _coded(rng, (n, 8), 0.02),
    }


def psc_arrays(n: int = 30, seed: int = 0) -> dict[str, np.ndarray]:
    """A continuum-body recording: Flex, Pressure_voltage N x 3; X/Y/Z_markers N x 3 x 6."""
    rng = np.random.default_rng(seed)
    return {
        "Flex": _coded(rng, (n, 3), 1.0),
        "Pressure_voltage": _coded(rng, (n, 3), 2.0),
        "X_markers": _coded(rng, (n, 3, 6), 10.0),
        "Y_markers": _coded(rng, (n, 3, 6), 20.0),
        "Z_markers": _coded(rng, (n, 3, 6), 30.0),
    }


def psf_expected(a: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """What docs/examples/psf.toml should make of ``a``: feature name -> column."""
    out = {"pressure": a["Pressure"][:, 0], "flex": a["Flex"][:, 0], "force": a["Force"][:, 0]}
    for i in range(8):
        out[f"marker_{i + 1:02d}_x"] = a["X_markers"][:, i] * 1000.0
        out[f"marker_{i + 1:02d}_y"] = a["Y_markers"][:, i] * 1000.0
    return out


# --- writers, one per format -----------------------------------------------------------------
def write_mat_v5(path: Path, variables: dict[str, np.ndarray]) -> Path:
    scipy.io.savemat(path, variables, format="5")
    return path


MATLAB_73_HEADER = "MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5 schema 1.00 ."


def write_mat_v73(path: Path, variables: dict[str, np.ndarray | str]) -> Path:
    """A v7.3 file laid out as MATLAB writes it.

    A 512-byte user block with MATLAB's text header, version 0x0200 and endian mark
    ``IM``; each array stored column-major, i.e. an N x 3 x 6 array as an HDF5 dataset
    of shape (6, 3, N), with a ``MATLAB_class`` attribute; text as uint16 ``char``.
    """
    with h5py.File(path, "w", userblock_size=512) as f:
        for name, value in variables.items():
            if isinstance(value, str):
                codes = np.array([[ord(c) for c in value]], dtype=np.uint16)  # MATLAB 1 x n char
                ds = f.create_dataset(name, data=codes.T)
                ds.attrs["MATLAB_class"] = np.bytes_(b"char")
                ds.attrs["MATLAB_int_decode"] = np.int32(2)
            else:
                ds = f.create_dataset(name, data=np.asarray(value, dtype=np.float64).T)
                ds.attrs["MATLAB_class"] = np.bytes_(b"double")
    header = MATLAB_73_HEADER.encode().ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02" + b"IM"
    with open(path, "r+b") as f:
        f.write(header.ljust(512, b"\x00"))
    return path


def write_npz(path: Path, variables: dict[str, np.ndarray]) -> Path:
    np.savez(path, **variables)
    return path


def write_npy_structured(path: Path, variables: dict[str, np.ndarray]) -> Path:
    """One record per sample, one field per variable (a field keeps its per-sample shape)."""
    n = len(next(iter(variables.values())))
    dtype = np.dtype([(k, np.float64, v.shape[1:]) for k, v in variables.items()])
    arr = np.zeros(n, dtype=dtype)
    for k, v in variables.items():
        arr[k] = v
    np.save(path, arr, allow_pickle=False)
    return path


def write_parquet(path: Path, variables: dict[str, np.ndarray]) -> Path:
    """N x 1 as a plain column, N x k as a fixed-size list column."""
    cols = {}
    for k, v in variables.items():
        if v.shape[1:] == (1,):
            cols[k] = pa.array(v[:, 0])
        else:
            cols[k] = pa.FixedSizeListArray.from_arrays(pa.array(v.reshape(-1)), v.shape[1])
    pq.write_table(pa.table(cols), path)
    return path


def write_csv_columns(path: Path, variables: dict[str, np.ndarray]) -> Path:
    """Each column of each variable as a CSV column ``<var>`` (N x 1) or ``<var>_<k>`` (k from 1)."""
    cols = {}
    for k, v in variables.items():
        if v.shape[1:] == (1,):
            cols[k] = v[:, 0]
        else:
            for j in range(v.shape[1]):
                cols[f"{k}_{j + 1}"] = v[:, j]
    pacsv.write_csv(pa.table(cols), path)
    return path


# --- map text ---------------------------------------------------------------------------------
def psf_file_tables() -> str:
    """The [[file]] part of the PSF example map."""
    text = PSF_MAP.read_text()
    return text[text.index("[[file]]") :]


def psf_csv_map() -> str:
    """The PSF example map rewritten for a CSV whose markers are columns X_markers_1 .. _8."""
    features = ["[dataset]\nfps = 10.0\n"]
    for name, src, unit, group in [
        ("pressure", "Pressure", "kPa", "inputs"),
        ("flex", "Flex", "V", "inputs"),
        ("force", "Force", "N", "targets.force"),
    ]:
        features.append(f'[[feature]]\nname = "{name}"\nsource = "{src}"\nunit = "{unit}"\ngroup = "{group}"\n')
    for axis in "xy":
        for i in range(1, 9):
            features.append(
                f'[[feature]]\nname = "marker_{i:02d}_{axis}"\nsource = "{axis.upper()}_markers_{i}"\nunit = "mm"\nscale = 1000.0\ngroup = "targets.markers"\n'
            )
    return "\n".join(features) + "\n" + psf_file_tables()


def cli(*args: object) -> subprocess.CompletedProcess:
    """``python -m psg.dataset ARGS`` run from the repository root."""
    return dataset_cli(*args, cwd=ROOT)
