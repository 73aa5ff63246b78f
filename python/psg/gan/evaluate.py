"""Judge synthetic windows against real ones with the field's metrics.

    python -m psg.evaluate --real REAL --synthetic SYN [--runs K] [--json] [--predictive timegan|ttgan|both]
        [--plots DIR] [--scale auto|real-minmax|none]

REAL and SYN are anything ``--data`` accepts (``sines``, ``stocks``, FILE.csv, FILE.npy, a data-set
directory). Both are windowed to SYN's length. Scores are computed on [0, 1] data: by default both sets
are min-max scaled with the *real* data's per-feature range (``none`` for ``sines``, which TimeGAN scores
as generated). If the sets differ in size, a seeded random subset of the larger one is used.

``--json`` prints one object: ``discriminative`` and ``predictive`` as {"mean", "std", "ci95", "values"}
over K runs (TimeGAN protocol unless ``--predictive ttgan``), ``predictive_ttgan`` with ``both``, the
cheap scores, the settings used, and the plot paths.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from psg import metrics
from psg.dataset import MinMaxScaler
from psg.gan.data import DataError, WindowSet, load_windows, read_npy
from psg.util.argtypes import positive_int


def infer_seq_len(spec: str) -> int:
    """The window length of a synthetic set: the array's T, or a data set's shortest episode."""
    path = Path(spec)
    if path.suffix == ".npy" and path.is_file():
        arr = read_npy(path, mmap_mode="r")
        if arr.ndim != 3:
            raise DataError(f"{path}: expected windows (n, T, F), got shape {arr.shape}")
        return int(arr.shape[1])
    if path.is_dir():
        import psg.dataset as psgds

        lengths = [len(e) for e in psgds.load(path).episodes]
        if lengths:
            return min(lengths)
    raise DataError(
        f"--synthetic {spec!r}: cannot tell its window length (give --seq-len), and it is not a "
        ".npy file or a data-set directory"
    )


def prepare(real: WindowSet, synthetic: WindowSet, scale: str, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Equal-sized, [0, 1]-scaled (n, T, F) arrays."""
    if real.windows.shape[1:] != synthetic.windows.shape[1:]:
        raise DataError(f"real windows are {real.windows.shape[1:]}, synthetic {synthetic.windows.shape[1:]}")
    named = not any(ws.source.endswith(".npy") for ws in (real, synthetic))  # .npy windows carry no names
    if named and synthetic.feature_names != real.feature_names:
        raise DataError(
            f"feature names differ: real {real.feature_names[:4]}..., synthetic {synthetic.feature_names[:4]}..."
        )
    r, s = real.windows, synthetic.windows
    rng = np.random.default_rng(seed)
    n = min(len(r), len(s))
    r, s = (x if len(x) == n else x[rng.choice(len(x), n, replace=False)] for x in (r, s))
    if scale == "auto":
        scale = "none" if real.source == "sines" else "real-minmax"
    if scale == "real-minmax":
        scaler = MinMaxScaler().fit(real.windows)
        r, s = scaler.transform(r), scaler.transform(s)
    elif scale != "none":
        raise ValueError(f"scale must be auto, real-minmax or none, got {scale!r}")
    return np.asarray(r, dtype=np.float32), np.asarray(s, dtype=np.float32)


def evaluate(
    real: np.ndarray,
    synthetic: np.ndarray,
    *,
    runs: int = 5,
    predictive: str = "timegan",
    seed: int = 0,
    disc_iterations: int = 2000,
    pred_iterations: int = 5000,
    pred_epochs: int = 100,
    plots: Path | None = None,
) -> dict[str, Any]:
    """Every metric on two prepared (n, T, F) arrays; the dict ``--json`` prints."""
    if runs < 1:
        raise ValueError(f"runs must be at least 1, got {runs}")
    if predictive not in ("timegan", "ttgan", "both"):
        raise ValueError(f"predictive must be timegan, ttgan or both, got {predictive!r}")
    t0 = time.perf_counter()
    out: dict[str, Any] = {
        "n_windows": int(len(real)),
        "window": list(real.shape[1:]),
        "runs": runs,
        "protocol": {
            "discriminative": f"TimeGAN, {disc_iterations} iterations",
            "predictive": f"TimeGAN, {pred_iterations} iterations"
            if predictive != "ttgan"
            else f"TTGAN, {pred_epochs} epochs",
            "interval": "std over runs (ddof=1); ci95 = 95% t half-width",
        },
        "discriminative": metrics.repeat(
            metrics.discriminative_score, runs, seed, real=real, synthetic=synthetic, iterations=disc_iterations
        ),
    }
    tt = lambda: metrics.repeat(
        metrics.predictive_score_ttgan,
        runs,
        seed,
        real=real,
        synthetic=synthetic,  # noqa: E731
        epochs=pred_epochs,
    )
    if predictive == "ttgan":
        out["predictive"] = tt()
    else:
        out["predictive"] = metrics.repeat(
            metrics.predictive_score_timegan, runs, seed, real=real, synthetic=synthetic, iterations=pred_iterations
        )
        if predictive == "both":
            out["predictive_ttgan"] = tt()
    out["marginal"] = metrics.marginal_score(real, synthetic)
    out["autocorrelation"] = metrics.autocorrelation_score(real, synthetic)
    out["correlation"] = metrics.correlation_score(real, synthetic)
    if plots is not None:
        out["plots"] = {k: str(v) for k, v in metrics.pca_tsne_plots(real, synthetic, plots, seed=seed).items()}
    out["wall_s"] = time.perf_counter() - t0
    return out


def _table(res: dict[str, Any]) -> None:
    from rich.table import Table

    from psg.util.console import console

    t = Table(title=f"real vs synthetic: {res['n_windows']} windows of {res['window']}, {res['runs']} runs")
    t.add_column("metric")
    t.add_column("value (lower is better)")
    for key in ("discriminative", "predictive", "predictive_ttgan"):
        if key in res:
            t.add_row(key, f"{res[key]['mean']:.4f} ± {res[key]['std']:.4f}")
    for key in ("marginal", "autocorrelation", "correlation"):
        t.add_row(key, f"{res[key]:.4f}")
    console().print(t)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m psg.evaluate", description=__doc__.split("\n\n")[0])
    p.add_argument("--real", required=True)
    p.add_argument("--synthetic", required=True)
    p.add_argument("--runs", type=positive_int, default=5, help="repetitions of each trained metric (default 5)")
    p.add_argument("--predictive", default="timegan", choices=("timegan", "ttgan", "both"))
    p.add_argument("--scale", default="auto", choices=("auto", "real-minmax", "none"))
    p.add_argument("--seq-len", type=positive_int, help="window length (default: the synthetic set's)")
    p.add_argument("--plots", type=Path, help="write pca.png and tsne.png here")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--disc-iterations", type=positive_int, default=2000, help="protocol: 2000")
    p.add_argument("--pred-iterations", type=positive_int, default=5000, help="protocol: 5000")
    p.add_argument("--pred-epochs", type=positive_int, default=100, help="TTGAN protocol: 100")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    a = p.parse_args(argv)
    try:
        seq_len = a.seq_len or infer_seq_len(a.synthetic)
        syn = load_windows(a.synthetic, seq_len, seed=a.seed, flag="--synthetic")
        real = load_windows(a.real, seq_len, seed=a.seed, flag="--real")
        r, s = prepare(real, syn, a.scale, a.seed)
        res = evaluate(
            r,
            s,
            runs=a.runs,
            predictive=a.predictive,
            seed=a.seed,
            disc_iterations=a.disc_iterations,
            pred_iterations=a.pred_iterations,
            pred_epochs=a.pred_epochs,
            plots=a.plots,
        )
    except (DataError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    res["real"], res["synthetic"] = a.real, a.synthetic
    if a.json:
        print(json.dumps(res))
    else:
        _table(res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
