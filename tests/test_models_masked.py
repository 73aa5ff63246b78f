"""Windows with gaps (NaN): finite losses, and the gap's values never reach a gradient."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from psg.gan import train as T
from psg.gan.data import DataError, WindowSet, load_windows
from psg.models import build_model

TINY = dict(n_features=3, seq_len=6, hidden=8, d_model=16, n_blocks=1, n_heads=2, d_ff=32)


@pytest.mark.parametrize("name", ["timegan", "ttgan"])
@pytest.mark.parametrize("mode", ["embedding", "supervised", "embedder", "generator", "discriminator"])
def test_gap_gives_a_finite_loss_and_its_values_do_not_reach_the_gradient(name: str, mode: str) -> None:
    torch.manual_seed(0)
    model = build_model(name, **TINY)
    x = torch.rand(8, 6, 3)
    z = torch.rand(8, 6, 3)
    m = torch.ones_like(x)
    m[0, 2:5, 1] = 0  # a gap in one window
    m[3, :, 0] = 0  # one feature missing for a whole window
    grads = []
    for fill in (float("nan"), 1e3):
        gapped = torch.where(m > 0, x, torch.full_like(x, fill))
        model.zero_grad()
        loss, _ = model(mode, gapped, z, None, m)
        assert torch.isfinite(loss)
        loss.backward()
        grads.append([p.grad.clone() for p in model.parameters() if p.grad is not None])
    assert grads[0], "the loss must reach some parameters"
    for a, b in zip(*grads):
        assert torch.isfinite(a).all()
        torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_observed_values_do_reach_the_gradient() -> None:
    torch.manual_seed(0)
    model = build_model("timegan", **TINY)
    x, m = torch.rand(8, 6, 3), torch.ones(8, 6, 3)
    m[0, 2, 1] = 0
    g = []
    for value in (0.1, 0.9):
        x[1, 2, 1] = value  # an observed value
        model.zero_grad()
        model("embedding", x, None, None, m)[0].backward()
        g.append(next(model.embedder.parameters()).grad.clone())
    assert not torch.equal(g[0], g[1])


def test_trainer_trains_on_gapped_windows(tmp_path) -> None:
    data = load_windows("sines", 8)
    w = data.windows[:200].copy()
    w[::3, 2:5, 1] = np.nan  # a third of the windows have a gap
    gapped = WindowSet(w, data.feature_names, source="gapped", gaps=True)
    cfg = T.make_config(
        "ttgan",
        "tiny",
        data="memory",
        out=str(tmp_path / "g"),
        iterations=3,
        holdout=0.1,
        quality_every=1,
        checkpoint_every=0,
    )
    tr = T.Trainer(cfg, gapped)
    assert tr.m is not None and not torch.isnan(tr.x).any()
    for _ in range(9):
        _, _, parts = tr.step()
        assert all(np.isfinite(float(v)) for v in parts.values())
    assert np.isfinite(tr.quality())  # scored on the complete held-out windows


def test_nan_is_refused_unless_the_set_declares_gaps() -> None:
    w = np.zeros((4, 6, 2), dtype=np.float32)
    w[0, 0, 0] = np.nan
    with pytest.raises(DataError, match="NaN"):
        WindowSet(w, ["a", "b"])
    w[0, 0, 0] = np.inf
    with pytest.raises(DataError, match="inf"):
        WindowSet(w, ["a", "b"], gaps=True)
