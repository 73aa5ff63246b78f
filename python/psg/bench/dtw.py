"""``python -m psg.bench dtw [--json]``: native DTW against dtw-python, and augmentation throughput.

- ``us_per_pair``: µs per DTW pair with warping path, T = 50, 24 channels, Sakoe-Chiba
  band 5, through ``dtw_batch`` (median of the repeats; ``us_per_pair_min`` the best);
  ``us_per_pair_single``: the same through one ``dtw`` call per pair (Python overhead included);
- ``dtw_python_us_per_pair``: dtw-python 1.x (``symmetric1``, same window, Euclidean) on
  the same pairs, ``ratio`` = dtw-python / native, ``paths_equal`` = pairs whose path and
  distance agree. dtw-python is GPL and test-only: without it these are null.
- ``augment_windows_per_s``: windows per second of each ``psg.augment`` method on
  gripper-shaped windows (T = 50, the gripper layout's features, 4 scenario classes).
Targets (issue 6): ``us_per_pair`` <= 10 and ``ratio`` >= 10.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from typing import Any

import numpy as np

LENGTH, CHANNELS, BAND = 50, 24, 5


def _pairs(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    walk = lambda: np.cumsum(rng.normal(size=(n, LENGTH, CHANNELS)), axis=1)  # noqa: E731
    return walk(), walk()


def bench_native(pairs: int, repeats: int) -> dict[str, float]:
    from psg._psg_io import dtw, dtw_batch

    a, b = _pairs(pairs)
    dtw_batch(a[:10], b[:10], window=BAND, return_path=True)  # warm-up
    batch = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        dtw_batch(a, b, window=BAND, return_path=True)
        batch.append((time.perf_counter() - t0) / pairs * 1e6)
    t0 = time.perf_counter()
    for k in range(pairs):
        dtw(a[k], b[k], window=BAND, return_path=True)
    single = (time.perf_counter() - t0) / pairs * 1e6
    return {"us_per_pair": statistics.median(batch), "us_per_pair_min": min(batch), "us_per_pair_single": single}


def bench_dtw_python(pairs: int) -> tuple[dict[str, Any], str | None]:
    try:
        from dtw import dtw as oracle
        from dtw import symmetric1
    except ImportError:
        return {}, "dtw-python not installed (test-only dependency: pip install dtw-python)"
    from psg._psg_io import dtw

    a, b = _pairs(pairs)
    kwargs = dict(
        step_pattern=symmetric1, window_type="sakoechiba", window_args={"window_size": BAND}, dist_method="euclidean"
    )
    t0 = time.perf_counter()
    results = [oracle(b[k], a[k], **kwargs) for k in range(pairs)]
    us = (time.perf_counter() - t0) / pairs * 1e6
    equal = 0
    for k, res in enumerate(results):
        d, p_idx, s_idx = dtw(a[k], b[k], window=BAND, return_path=True)
        equal += bool(
            np.array_equal(p_idx, res.index2)
            and np.array_equal(s_idx, res.index1)
            and abs(d - res.distance) <= 1e-9 * max(1.0, d)
        )
    return {"dtw_python_us_per_pair": us, "paths_equal": equal, "paths_compared": pairs}, None


def bench_augment(n_windows: int) -> dict[str, float]:
    import psg.augment as A
    from psg.dataset.features import GRIPPER

    rng = np.random.default_rng(1)
    x = rng.uniform(0, 1, size=(n_windows, LENGTH, GRIPPER.n_features))
    labels = np.arange(n_windows) % 4
    ctx = A.context_from_groups(GRIPPER.names, GRIPPER.units, GRIPPER.groups, labels=labels)
    out = {}
    for name in A.METHODS:
        t0 = time.perf_counter()
        A.apply(name, x, 2, ctx)
        out[name] = n_windows / (time.perf_counter() - t0)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m psg.bench dtw")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object")
    p.add_argument("--pairs", type=int, default=2000, help="pairs per native timing run")
    p.add_argument("--repeats", type=int, default=7, help="native timing runs (median reported)")
    p.add_argument("--oracle-pairs", type=int, default=200, help="pairs timed and compared with dtw-python")
    p.add_argument("--aug-windows", type=int, default=2000, help="windows per augmentation throughput run")
    a = p.parse_args(argv)

    native = bench_native(a.pairs, a.repeats)
    oracle, why = bench_dtw_python(a.oracle_pairs)
    ref = oracle.get("dtw_python_us_per_pair")
    result: dict[str, Any] = {
        "length": LENGTH,
        "channels": CHANNELS,
        "band": BAND,
        **{k: round(v, 3) for k, v in native.items()},
        "dtw_python_us_per_pair": None if ref is None else round(ref, 2),
        "ratio": None if ref is None else round(ref / native["us_per_pair"], 1),
        "paths_equal": oracle.get("paths_equal"),
        "paths_compared": oracle.get("paths_compared"),
        "dtw_python_note": why,
        "augment_windows_per_s": {k: round(v, 1) for k, v in bench_augment(a.aug_windows).items()},
        "augment_windows": a.aug_windows,
    }
    if a.json:
        print(json.dumps(result))
        return 0
    from rich.table import Table

    from psg.util.console import print_table

    t = Table(
        "metric", "psg (Rust)", "dtw-python", title=f"DTW, T={LENGTH}, {CHANNELS} channels, band {BAND}, with path"
    )
    t.add_row(
        "µs / pair (batch, median)",
        f"{native['us_per_pair']:.2f} (target <= 10)",
        "n/a" if ref is None else f"{ref:.1f}",
    )
    t.add_row("µs / pair (batch, best)", f"{native['us_per_pair_min']:.2f}", "")
    t.add_row("µs / pair (one call each)", f"{native['us_per_pair_single']:.2f}", "")
    t.add_row("speed-up", "n/a" if ref is None else f"{result['ratio']:.1f}x (target >= 10)", "")
    t.add_row("paths equal", "" if ref is None else f"{oracle['paths_equal']}/{oracle['paths_compared']}", "")
    if why:
        t.add_row("note", why, "")
    print_table(t)
    t2 = Table("method", "windows / s", title=f"psg.augment, {a.aug_windows} gripper windows of {LENGTH} steps")
    for k, v in result["augment_windows_per_s"].items():
        t2.add_row(k, f"{v:,.0f}")
    print_table(t2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
