"""One condition's result on the test set: what a run gives back and what the resume store keeps."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass
class Scored:
    nrmse: dict[str, float]  # target sub-group -> NRMSE in % on the test set
    record: dict[str, Any]  # seed, sizes, epochs: what results.json keeps per run
    prediction: np.ndarray  # (n_test, T, F) physical units: the truth with the targets replaced by predictions
