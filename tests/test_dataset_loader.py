"""Loading for training: split per scenario, windows, MinMax scaling, selection."""

from __future__ import annotations

import numpy as np
import pytest

import psg.dataset as D
from _dataset_util import SCENARIOS, synthetic


@pytest.fixture
def ds(tmp_path):
    # scenario osc-free has two episodes (30 + 40 samples), the others one of 70
    root, _ = synthetic(tmp_path / "ds", lengths=(30, 70, 70, 70, 40))
    return D.load(root)


def test_split_per_scenario_first_train_last_test(ds):
    train, test = D.split(ds, train=50, test=20)
    by = lambda eps, s: [e for e in eps if e.meta["scenario"] == s]  # noqa: E731
    osc_free = np.concatenate([e.data for e in ds.episodes if e.meta["scenario"] == "osc-free"])
    tr = by(train, "osc-free")
    assert [len(e) for e in tr] == [30, 20]  # crosses into the second episode, as two slices
    np.testing.assert_array_equal(np.concatenate([e.data for e in tr]), osc_free[:50])
    np.testing.assert_array_equal(np.concatenate([e.data for e in by(test, "osc-free")]), osc_free[-20:])
    for s in SCENARIOS:
        assert sum(len(e) for e in by(train, s)) == 50 and sum(len(e) for e in by(test, s)) == 20


def test_split_fractions_rest_and_errors(ds):
    train, test = D.split(ds, train=0.75, test=None)
    assert sum(len(e) for e in train) + sum(len(e) for e in test) == 280
    with pytest.raises(ValueError, match="fewer than train 9000"):
        D.split(ds)  # the paper's default needs 12000 samples per scenario
    train, test = D.split(ds, train=200, test=80, by=None)
    assert sum(len(e) for e in train) == 200


def test_windows_shape_stride_and_values():
    x = np.arange(20 * 3, dtype=float).reshape(20, 3)
    w = D.windows(x, 5)
    assert w.shape == (16, 5, 3)
    np.testing.assert_array_equal(w[3], x[3:8])
    w2 = D.windows(x, 5, stride=4)
    assert w2.shape == (4, 5, 3) and np.array_equal(w2[1], x[4:9])
    assert D.windows(x[:3], 5).shape == (0, 5, 3)
    with pytest.raises(ValueError):
        D.windows(x[:, 0], 5)


def test_episode_windows_never_cross_boundaries_and_drop_nan(ds):
    train, _ = D.split(ds, train=50, test=20)
    w = D.episode_windows(train, length=10)
    assert w.shape == (sum(len(e) - 9 for e in train), 10, 99)
    train[0].data[5, 0] = np.nan
    assert len(D.episode_windows(train, length=10)) == len(w) - 6


def test_minmax_scaler_fit_on_train_inverse_and_state_dict(ds):
    train, test = D.split(ds, train=50, test=20)
    xtr = np.concatenate([e.data for e in train])
    sc = D.MinMaxScaler().fit(xtr, ds.feature_names)
    z = sc.transform(xtr)
    np.testing.assert_allclose(z.min(axis=0), 0, atol=1e-12)
    np.testing.assert_allclose(z.max(axis=0), 1, atol=1e-12)
    xte = D.episode_windows(test, 10)
    np.testing.assert_allclose(sc.inverse_transform(sc.transform(xte)), xte, atol=1e-12)
    sd = sc.state_dict()
    assert all(isinstance(v, list) for k, v in sd.items() if k != "feature_names")
    sc2 = D.MinMaxScaler.from_state_dict(sd)
    np.testing.assert_array_equal(sc2.transform(xte), sc.transform(xte))
    const = np.ones((5, 2))
    assert np.all(D.MinMaxScaler((-1, 1)).fit(const).transform(const) == -1)  # no division by zero
    with pytest.raises(RuntimeError):
        D.MinMaxScaler().transform(xtr)


def test_minmax_ignores_nan_when_fitting():
    x = np.array([[0.0, np.nan], [2.0, 4.0], [1.0, 2.0]])
    z = D.MinMaxScaler().fit(x).transform(x)
    assert z[1, 1] == 1.0 and z[2, 1] == 0.0 and np.isnan(z[0, 1])


def test_select_by_scenario_and_behaviour(ds):
    assert {e.meta["scenario"] for e in D.select(ds, behaviour="tip").episodes} == {"osc-tip", "rand-tip"}
    assert len(D.select(ds, scenario=["osc-free", "rand-free"]).episodes) == 3
    assert {e.meta["scenario"] for e in D.select(ds, actuation="random").episodes} == {"rand-free", "rand-tip"}
    assert D.select(ds, scenario="nope").episodes == []
