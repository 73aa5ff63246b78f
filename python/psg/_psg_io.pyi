"""Type stubs for the native module ``psg._psg_io`` (Rust, PyO3).

Each area keeps its own section headed ``# --- <area> ---``; edit only yours.
"""
from __future__ import annotations

import numpy as np
import numpy.typing as npt

__version__: str

# --- dtw ---
# Banded DTW with the augmentation reference's rules: symmetric step pattern
# (dtw-python ``symmetric1``), Euclidean local cost over channels, Sakoe-Chiba band
# ``|i - j| <= window`` with ``window=None`` meaning ceil(max(P, S) / 10), ties in the
# traceback resolved diagonal > up (prototype step) > left (sample step).
# Inputs are converted to float64; NaN/inf, empty series, mismatched channels and a
# band narrower than the length difference raise ValueError.

def dtw(
    prototype: npt.ArrayLike,  # (P,) or (P, C)
    sample: npt.ArrayLike,  # (S,) or (S, C)
    *,
    window: int | None = None,
    return_path: bool = False,
) -> float | tuple[float, npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """Distance, or ``(distance, prototype_idx, sample_idx)`` with ``return_path=True``."""

def dtw_batch(
    prototypes: npt.ArrayLike,  # (N, P, C)
    samples: npt.ArrayLike,  # (N, S, C)
    *,
    window: int | None = None,
    return_path: bool = False,
) -> (
    npt.NDArray[np.float64]
    | tuple[npt.NDArray[np.float64], npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int64]]
):
    """Distances ``(N,)``, or ``(distances, prototype_idx, sample_idx, offsets)``: pair k's
    path is ``prototype_idx[offsets[k]:offsets[k+1]]`` / ``sample_idx[...]``. Runs without the GIL."""

# --- end dtw ---
