"""Reading a virtual sampler's rows until a condition holds (every wait is on the sampler's rows)."""

from __future__ import annotations

from typing import Any

import numpy as np


def rows_until(sampler: Any, cond: Any, limit: int = 200_000) -> dict[str, np.ndarray]:
    """Read batches (waiting in Rust) until ``cond(rows so far)`` holds; concatenated rows."""
    parts: list[dict[str, np.ndarray]] = []
    seen = 0
    while seen < limit:
        b = sampler.read(5.0)
        assert len(b["tick"]), "the virtual sampler stopped producing rows"
        parts.append(b)
        seen += len(b["tick"])
        rows = {k: np.concatenate([p[k] for p in parts]) for k in ("tick", "values", "flags")}
        if cond(rows):
            return rows
    raise AssertionError("condition never met")
