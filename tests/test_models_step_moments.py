"""step_moments: V on the steps X[t+1] - X[t] joins the generator's loss with its weight, masked like V,
and the fast joint iteration still matches the reference with it on."""

from __future__ import annotations

import pytest
import torch

from _models_util import assert_same_training, train_reference_and_fast
from psg.models import build_model
from psg.models.timegan import moment_loss

TINY = dict(n_features=3, seq_len=6, hidden=8, d_model=16, n_blocks=1, n_heads=2, d_ff=32)


def _generator_loss(weight: float) -> tuple[torch.Tensor, dict, torch.Tensor, torch.Tensor]:
    torch.manual_seed(0)
    model = build_model("timegan", **TINY, step_moments=weight)
    x, x_hat = torch.rand(8, 6, 3), torch.rand(8, 6, 3, requires_grad=True)
    y, y_e, gs = torch.randn(8, 6, 1), torch.randn(8, 6, 1), torch.tensor(0.01)
    loss, parts = model.generator_loss(y, y_e, gs, x_hat, x, None)
    return loss, parts, x_hat, x


def test_the_step_term_adds_its_weight_times_v_on_the_steps() -> None:
    base, parts, _, _ = _generator_loss(0.0)
    assert "v_step" not in parts  # off: TimeGAN's loss, term for term
    loss, parts, x_hat, x = _generator_loss(0.5)
    expected = moment_loss(x_hat.diff(dim=1), x.diff(dim=1))
    torch.testing.assert_close(parts["v_step"], expected)
    torch.testing.assert_close(loss - base, 100 * 0.5 * expected)
    assert float(parts["v_step"].detach()) > 0


def test_a_step_with_a_gap_at_either_end_gives_no_gradient() -> None:
    m = torch.ones(8, 6, 3)
    m[0, 2, 1] = 0  # a gap: the steps 1->2 and 2->3 of feature 1 in window 0 are not observed
    grads = []
    for fill in (0.0, 1e3):
        torch.manual_seed(0)
        model = build_model("timegan", **TINY, step_moments=1.0)
        x = torch.rand(8, 6, 3)
        x = torch.where(m > 0, x, torch.full_like(x, fill))
        x_hat = torch.rand(8, 6, 3, requires_grad=True)
        y, y_e = torch.randn(8, 6, 1), torch.randn(8, 6, 1)
        loss, parts = model.generator_loss(y, y_e, torch.tensor(0.01), x_hat, x, None, m)
        assert torch.isfinite(loss) and torch.isfinite(parts["v_step"])
        loss.backward()
        grads.append(x_hat.grad.clone())
    torch.testing.assert_close(grads[0], grads[1], rtol=0, atol=0)


@pytest.mark.parametrize("model", ["timegan", "ttgan"])
def test_fast_joint_iteration_matches_the_reference_with_step_moments(model: str) -> None:
    runs = train_reference_and_fast(model, {"step_moments": 1.0})  # 4 embedding, 4 supervised, 4 joint steps
    assert all("v_step" in losses[-1] for losses, _ in runs.values())
    assert_same_training(runs[False], runs[True])
