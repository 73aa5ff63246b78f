"""One fitted (or kept) plant parameter, and the robust statistics the estimators share."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass
class Estimate:
    key: str  # config key, "section.name" (firmware_sim/config/psg.toml)
    value: Any  # the value written (the default when not identified)
    identified: bool  # True: estimated from the data; False: the default is kept
    basis: str  # the data behind it (or why it is not identifiable from this data set)
    quality: str = ""  # a quality figure: fit R², relative standard error, samples used
    rel_se: float | None = None  # relative standard error of the estimate, when known
    written: bool = True  # False: measured and reported, but the plant has no key for it


def noise_std(x: np.ndarray) -> float:
    """White-noise std of a signal from its second differences, robust to steps and
    ramps: the MAD of Δ²x (std √6·σ for white noise) over √6. NaN-aware; NaN if too few."""
    d2 = np.diff(np.asarray(x, float), n=2, axis=0).ravel()
    d2 = d2[np.isfinite(d2)]
    if d2.size < 20:
        return float("nan")
    mad = np.median(np.abs(d2 - np.median(d2)))
    return float(1.4826 * mad / np.sqrt(6.0))


def rel_se_from_jacobian(jac: np.ndarray, resid: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Relative standard errors of least-squares parameters from the Jacobian at the optimum."""
    n, p = jac.shape
    s2 = float(resid @ resid) / max(n - p, 1)
    try:
        cov = np.linalg.pinv(jac.T @ jac) * s2
    except np.linalg.LinAlgError:
        return np.full(p, np.inf)
    se = np.sqrt(np.clip(np.diag(cov), 0, None))
    return se / np.maximum(np.abs(x), 1e-12)


def r_squared(y: np.ndarray, yhat: np.ndarray) -> float:
    y, yhat = np.asarray(y, float), np.asarray(yhat, float)
    ss = float(np.sum((y - y.mean()) ** 2))
    return 1.0 - float(np.sum((y - yhat) ** 2)) / ss if ss > 0 else float("nan")
