"""The paper's experiments as one command that writes a report (issue 6, any data set with groups: issue 7).

    python -m psg.experiment a|b|compensation --data DIR --preset quick|paper --out REPORT_DIR

- ``a``: per scenario and Overall, the inference model trained on Complete, Half, Synthetic (TTGAN
  trained on Half), Mixed (Half + Synthetic) and Half + each psg.augment method; plus predictive
  scores of TimeGAN and TTGAN synthetic sets and t-SNE figures.
- ``compensation``: 100 / 50 / 25 / 12.5 % of the original data: Original-only, Synthetic-only and
  Compensated (original + synthetic up to the full size) against the Complete line.
- ``b``: half of one behaviour removed; Complete, Skewed, Mixed-CTTGAN (synthetic of the removed
  behaviour only) and Mixed-TTGAN.

Writes REPORT_DIR/report.md, REPORT_DIR/results.json and REPORT_DIR/figures/*.png.
"""

from .config import PRESETS, ExperimentConfig, make_config
from .data import ExperimentError, prepare
from .run import run_experiment

__all__ = ["PRESETS", "ExperimentConfig", "ExperimentError", "make_config", "prepare", "run_experiment"]
