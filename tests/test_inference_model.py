"""Inference model and its training loop: shapes from groups, heads, presets, early stopping."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from psg.experiment.inference import InferenceTrainConfig, predict, train_inference
from psg.models.inference import PRESETS, InferenceConfig, InferenceModel

GROUPS = {"inputs": ["p", "f"], "targets": {"force": ["F1", "F2"], "markers": ["mx", "my", "mz"]}}


@pytest.mark.parametrize("separate", [False, True])
def test_shapes_follow_the_groups_and_heads_split(separate):
    cfg = InferenceConfig.from_groups(GROUPS, "quick", separate_models=separate)
    assert cfg.n_inputs == 2 and cfg.targets == {"force": 2, "markers": 3} and cfg.n_outputs == 5
    model = InferenceModel(cfg)
    y = model(torch.zeros(4, 50, 2))
    assert y.shape == (4, 50, 5)
    parts = model.split(y)
    assert parts["force"].shape == (4, 50, 2) and parts["markers"].shape == (4, 50, 3)
    assert hasattr(model, "bodies") == separate


def test_presets_match_the_paper_and_the_authors_checkpoints():
    paper = InferenceConfig.from_groups(GROUPS, "paper")
    assert (paper.cell, paper.num_layers) == ("lstm", 3)
    ckpt = InferenceConfig.from_groups(GROUPS, "authors_checkpoint")
    assert (ckpt.cell, ckpt.num_layers, ckpt.hidden, ckpt.separate_models) == ("gru", 4, 128, True)
    assert InferenceModel(ckpt).bodies["force"].rnn.num_layers == 4
    with pytest.raises(ValueError, match="cell"):
        InferenceConfig(n_inputs=2, targets={"force": 1}, cell="rnn")
    with pytest.raises(ValueError, match="unknown preset"):
        InferenceConfig.from_groups(GROUPS, "huge")
    assert set(PRESETS) >= {"paper", "authors_checkpoint", "quick"}


def _toy(n: int = 160, length: int = 20, seed: int = 0) -> np.ndarray:
    """Targets are smooth functions of the inputs, so a model can learn them."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, length)
    phase = rng.uniform(0, 2 * np.pi, size=(n, 1))
    a = 0.5 + 0.4 * np.sin(t + phase)
    b = 0.5 + 0.4 * np.cos(0.5 * t + phase)
    return np.stack([a, b, a * b, a**2, b, 1 - a, 0.5 * (a + b)], axis=-1)  # (n, T, 7)


def test_training_learns_is_seeded_and_stops_early():
    w = _toy()
    cols = {"force": [2, 3], "markers": [4, 5, 6]}
    cfg = InferenceTrainConfig(
        preset="quick", model_args={"hidden": 16}, max_epochs=25, batch_size=32, lr=1e-2, patience=3, seed=1, threads=1
    )
    r1 = train_inference(w, [0, 1], cols, cfg)
    r2 = train_inference(w, [0, 1], cols, cfg)
    assert [h["val_loss"] for h in r1.history] == [h["val_loss"] for h in r2.history]
    assert r1.history[-1]["train_loss"] < r1.history[0]["train_loss"] / 3
    assert 1 <= r1.best_epoch <= len(r1.history)
    best = min(h["val_loss"] for h in r1.history)
    assert r1.history[r1.best_epoch - 1]["val_loss"] == best
    pred = predict(r1.model, w[:, :, [0, 1]])
    assert pred.shape == (160, 20, 5)
    # Early stopping: with a learning rate far too high the validation loss stops improving at once.
    r3 = train_inference(
        w[:40],
        [0, 1],
        cols,
        InferenceTrainConfig(
            preset="quick", model_args={"hidden": 8}, max_epochs=100, patience=2, lr=3.0, seed=2, threads=1
        ),
    )
    assert len(r3.history) < 100 and r3.best_epoch == len(r3.history) - 2


def test_bad_training_data_is_rejected():
    w = _toy(n=10)
    with pytest.raises(ValueError, match="at least 2"):
        train_inference(w[:1], [0, 1], {"force": [2]})
    w[3, 4, 0] = np.nan  # a missing input (a missing target is masked instead, see below)
    with pytest.raises(ValueError, match="NaN or inf in an input"):
        train_inference(w, [0, 1], {"force": [2]})


def test_batches_per_epoch_gives_every_set_the_same_steps():
    import torch

    from psg.experiment.inference import _epoch_batches

    gen = torch.Generator().manual_seed(0)
    small, large = np.arange(50), np.arange(1000)
    for idx in (small, large):
        batches = _epoch_batches(idx, 16, 10, gen)
        assert len(batches) == 10 and all(len(b) == 16 for b in batches)
        assert set(torch.cat(batches).tolist()) <= set(idx.tolist())
    # Within one pass no window repeats; the small set needs several reshuffled passes.
    first_pass = torch.cat(_epoch_batches(small, 16, 3, gen)).tolist()
    assert len(set(first_pass)) == len(first_pass) == 48
    assert sum(len(b) for b in _epoch_batches(small, 16, 0, gen)) == 50  # 0 = one whole pass, last batch partial
    w = _toy(n=40)
    cfg = InferenceTrainConfig(
        preset="quick", model_args={"hidden": 8}, max_epochs=2, batch_size=8, batches_per_epoch=7, seed=0, threads=1
    )
    assert len(train_inference(w, [0, 1], {"force": [2]}, cfg).history) == 2


def test_a_missing_target_adds_nothing_to_the_loss_or_its_gradient():
    from psg.experiment.inference import _loss, group_slices

    slices = group_slices({"force": [0, 1], "markers": [2, 3, 4]})
    truth = torch.rand(3, 6, 5)
    truth[1, 2, 3] = float("nan")  # an occluded marker coordinate
    pred = torch.rand(3, 6, 5, requires_grad=True)
    loss = _loss(pred, truth, slices)
    loss.backward()
    assert torch.isfinite(loss) and pred.grad[1, 2, 3] == 0.0 and (pred.grad[1, 2, 2] != 0.0)
    # The loss is the same whatever is predicted there, and equals the MSE over the observed values only.
    other = pred.detach().clone()
    other[1, 2, 3] = 1e6
    assert _loss(other, truth, slices) == pytest.approx(loss.item())
    seen = ~torch.isnan(truth[..., 2:])
    markers = ((pred.detach()[..., 2:] - truth[..., 2:])[seen] ** 2).mean()
    force = ((pred.detach()[..., :2] - truth[..., :2]) ** 2).mean()
    assert loss.item() == pytest.approx(((markers + force) / 2).item(), rel=1e-6)


def test_training_with_masked_targets_and_a_given_validation_set():
    w = _toy(n=60)
    w[::3, 5:9, 4] = np.nan  # every third window misses a marker for 4 steps
    cols = {"force": [2, 3], "markers": [4, 5, 6]}
    val = _toy(n=20, seed=5)
    cfg = InferenceTrainConfig(
        preset="quick", model_args={"hidden": 8}, max_epochs=4, batch_size=16, lr=1e-2, seed=0, threads=1
    )
    r = train_inference(w, [0, 1], cols, cfg, val=val)
    assert len(r.history) == 4 and all(np.isfinite(h["val_loss"]) and np.isfinite(h["train_loss"]) for h in r.history)
    assert all(torch.isfinite(p).all() for p in r.model.parameters())
    bad = val.copy()
    bad[0, 0, 1] = np.nan  # a missing input cannot be masked
    with pytest.raises(ValueError, match="validation windows hold NaN or inf in an input"):
        train_inference(w, [0, 1], cols, cfg, val=bad)
    with pytest.raises(ValueError, match="no observed value"):
        train_inference(np.where(np.isin(np.arange(7), [2, 3]), np.nan, w), [0, 1], cols, cfg, val=val)


def test_warm_up_then_cosine_reaches_the_floor_at_the_budget_end():
    from psg.experiment.inference import _lr_factor

    cfg = InferenceTrainConfig(schedule="cosine", min_lr_ratio=0.1)
    factors = [_lr_factor(cfg, s, 100, 10) for s in range(100)]
    assert factors[0] == pytest.approx(0.1) and factors[9] == pytest.approx(1.0)
    assert all(a >= b for a, b in zip(factors[10:], factors[11:])) and factors[-1] == pytest.approx(0.1, abs=1e-3)
    with pytest.raises(ValueError, match="schedule"):
        train_inference(_toy(n=8), [0, 1], {"force": [2]}, InferenceTrainConfig(schedule="step"))
