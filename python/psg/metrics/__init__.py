"""Quality metrics for synthetic time series (real vs synthetic windows, both scaled to [0, 1]).

* :func:`discriminative_score` (TimeGAN protocol), :func:`predictive_score_timegan`,
  :func:`predictive_score_ttgan`: trained post-hoc models, so they are repeated (:func:`repeat`).
* :func:`marginal_score`, :func:`autocorrelation_score`, :func:`correlation_score`: cheap, deterministic.
* :func:`pca_tsne_plots`: the usual pictures.
* :mod:`psg.metrics.nrmse`: NRMSE of the inference models, per target sub-group.

Names are imported on first use, so ``import psg.metrics.nrmse`` does not pull in torch or matplotlib.
"""

from __future__ import annotations

import importlib
from typing import Any, Callable

import numpy as np

_WHERE = {
    "discriminative_score": "discriminative",
    "predictive_score_timegan": "predictive",
    "predictive_score_ttgan": "predictive",
    "marginal_score": "stats",
    "autocorrelation_score": "stats",
    "correlation_score": "stats",
    "pca_tsne_plots": "visual",
}


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        return getattr(importlib.import_module(f"psg.metrics.{_WHERE[name]}"), name)
    raise AttributeError(f"module 'psg.metrics' has no attribute {name!r}")


def repeat(score: Callable[..., float], runs: int = 5, seed: int = 0, **kwargs: object) -> dict[str, Any]:
    """Run a stochastic score ``runs`` times (seeds seed..seed+runs-1): mean, std, 95 % t half-width, values."""
    from scipy import stats

    values = [float(score(seed=seed + k, **kwargs)) for k in range(runs)]
    std = float(np.std(values, ddof=1)) if runs > 1 else 0.0
    ci95 = float(stats.t.ppf(0.975, runs - 1) * std / np.sqrt(runs)) if runs > 1 else 0.0
    return {"mean": float(np.mean(values)), "std": std, "ci95": ci95, "values": values}


__all__ = [*_WHERE, "repeat"]
