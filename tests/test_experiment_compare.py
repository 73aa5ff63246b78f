"""Paired comparisons: the t-interval over seeds and the verdict read from it, on constructed cases."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from psg.experiment.compare import by_seed, compare, paired_t_interval, verdict


def test_identical_results_give_an_interval_containing_zero():
    a = [1.2, 0.9, 1.4, 1.1, 1.0]
    diff, ci = paired_t_interval(a, list(a))
    assert diff == 0.0 and ci[0] <= 0.0 <= ci[1]
    assert verdict(ci) == "no difference shown"


def test_a_known_shift_is_recovered_whatever_the_seeds_share():
    rng = np.random.default_rng(0)
    b = rng.uniform(0.5, 3.0, size=5)  # large run-to-run spread, shared by both conditions of a seed
    a = b - 0.25 + rng.normal(0, 0.01, size=5)
    diff, ci = paired_t_interval(a, b)
    assert diff == pytest.approx(-0.25, abs=0.02) and ci[0] < -0.25 < ci[1] and ci[1] < 0
    assert verdict(ci) == "better" and verdict(paired_t_interval(b, a)[1]) == "worse"
    # The textbook interval: mean ± t(0.975, 4) sd / sqrt(5).
    d = a - b
    half = stats.t.ppf(0.975, 4) * d.std(ddof=1) / np.sqrt(5)
    assert ci == pytest.approx([d.mean() - half, d.mean() + half])


def test_an_unpaired_spread_hides_no_shift_and_one_seed_gives_no_interval():
    diff, ci = paired_t_interval([1.0, 3.0, 1.0], [2.0, 1.0, 2.5])  # differences -1, +2, -1.5
    assert ci[0] < 0 < ci[1] and verdict(ci) == "no difference shown"
    assert paired_t_interval([1.0], [2.0]) == (-1.0, None) and verdict(None) == "no difference shown"
    with pytest.raises(ValueError, match="equal lengths"):
        paired_t_interval([1.0, 2.0], [1.0])
    with pytest.raises(ValueError, match="finite"):
        paired_t_interval([1.0, float("nan")], [1.0, 2.0])


def test_compare_pairs_runs_by_seed_not_by_order():
    records = [{"condition": "Mixed", "seed": s, "nrmse": {"force": 1.0 + s}} for s in (2, 0, 1)]
    records += [{"condition": "Half", "seed": s, "nrmse": {"force": 1.5 + s}} for s in (0, 1, 2)]
    (c,) = compare(by_seed(records), "Mixed", "Half", ["force"])
    assert c["diff_mean"] == pytest.approx(-0.5) and c["ci95"] == pytest.approx([-0.5, -0.5])
    assert (c["a"], c["b"], c["group"], c["n"]) == ("Mixed", "Half", "force", 3)
    # A zero-width interval below 0: better.
    assert c["verdict"] == "better"
