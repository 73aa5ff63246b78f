"""sliced: the sliced distance between whole generated and real windows joins the generator's loss with
its weight, counts complete real windows only, and the fast joint iteration still matches the reference."""

from __future__ import annotations

import pytest
import torch

from _models_util import assert_same_training, train_reference_and_fast
from psg.gan import train as T
from psg.models import build_model
from psg.models.timegan import sliced_distance

TINY = dict(n_features=3, seq_len=6, hidden=8, d_model=16, n_blocks=1, n_heads=2, d_ff=32)


def _generator_loss(weight: float, m: torch.Tensor | None = None, fill: float = 0.0):
    torch.manual_seed(0)
    model = build_model("timegan", **TINY, sliced=weight, sliced_directions=32)
    x, x_hat = torch.rand(8, 6, 3), torch.rand(8, 6, 3, requires_grad=True)
    if m is not None:
        x = torch.where(m > 0, x, torch.full_like(x, fill))
    y, y_e, gs = torch.randn(8, 6, 1), torch.randn(8, 6, 1), torch.tensor(0.01)
    loss, parts = model.generator_loss(y, y_e, gs, x_hat, x, None, m)
    return model, loss, parts, x_hat, x


def test_the_sliced_term_adds_its_weight_times_the_root_of_the_distance() -> None:
    _, base, parts, _, _ = _generator_loss(0.0)
    assert "sw" not in parts  # off: TimeGAN's loss, term for term
    model, loss, parts, x_hat, x = _generator_loss(0.5)
    dirs = model.slice_directions
    assert dirs.shape == (32, 18) and torch.allclose(dirs.norm(dim=1), torch.ones(32))
    # by hand: per direction, the k-th smallest projection of X^ against the k-th smallest of X
    p_hat = torch.stack([torch.sort(x_hat.detach().reshape(8, -1) @ d).values for d in dirs])
    p = torch.stack([torch.sort(x.reshape(8, -1) @ d).values for d in dirs])
    expected = ((p_hat - p) ** 2).mean()
    torch.testing.assert_close(parts["sw"].detach(), expected)
    torch.testing.assert_close(loss - base, 100 * 0.5 * torch.sqrt(expected + 1e-12))
    assert float(expected) > 0
    assert "slice_directions" not in model.state_dict()  # a constant of the model, not a weight


def test_the_directions_are_the_same_in_every_model() -> None:
    a = build_model("ttgan", **TINY, sliced=1.0).slice_directions
    b = build_model("ttgan", **TINY, sliced=1.0).slice_directions
    torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_a_negative_weight_or_no_direction_is_refused() -> None:
    for bad in (dict(sliced=-1.0), dict(sliced=1.0, sliced_directions=0)):
        with pytest.raises(ValueError, match="sliced"):
            build_model("timegan", **TINY, **bad)


def test_only_complete_real_windows_count_and_a_gap_reaches_no_gradient() -> None:
    m = torch.ones(8, 6, 3)
    m[0, 2, 1] = 0  # window 0 has a gap: it leaves the real side, 7 windows against 8 generated
    grads = []
    for fill in (0.0, 1e3):
        model, loss, parts, x_hat, x = _generator_loss(1.0, m, fill)
        assert torch.isfinite(loss) and torch.isfinite(parts["sw"])
        torch.testing.assert_close(parts["sw"], sliced_distance(x_hat, x[1:], model.slice_directions))
        loss.backward()
        grads.append(x_hat.grad.clone())
    torch.testing.assert_close(grads[0], grads[1], rtol=0, atol=0)


def test_a_batch_without_a_complete_real_window_adds_nothing() -> None:
    m = torch.ones(8, 6, 3)
    m[:, 0, 0] = 0
    _, base, _, _, _ = _generator_loss(0.0, m)
    _, loss, parts, x_hat, _ = _generator_loss(1.0, m)
    assert float(parts["sw"].detach()) == 0.0
    torch.testing.assert_close(loss, base + 100 * torch.sqrt(torch.tensor(1e-12)))
    loss.backward()
    assert torch.isfinite(x_hat.grad).all()


@pytest.mark.parametrize("model", ["timegan", "ttgan"])
def test_fast_joint_iteration_matches_the_reference_with_sliced(model: str) -> None:
    runs = train_reference_and_fast(model, {"sliced": 1.0})  # 4 embedding, 4 supervised, 4 joint steps
    assert all("sw" in losses[-1] for losses, _ in runs.values())
    # Weights to within one Adam step (the tiny preset's lr, 1e-3): the term's gradient is large next to
    # the others, and Adam turns a rounding difference in an element whose gradient is near zero into up
    # to a whole step (seen: 8.4e-4 in one of 192 generator weights, TTGAN). The losses of every step
    # still agree to 1e-4; a real difference in the mathematics would show there first.
    assert_same_training(runs[False], runs[True], weight_atol=1e-3)


def test_the_cpu_preset_turns_it_on_for_ttgan_and_timegan_and_quick_experiments_use_it() -> None:
    from psg.experiment.config import make_config as experiment_config

    for model in ("ttgan", "timegan"):
        assert T.make_config(model, "cpu").model_args["sliced"] == 1.0
        assert T.make_config(model, "cpu", model_args={"sliced": 0.0}).model_args["sliced"] == 0.0  # --set wins
    for model, preset in (("cttgan", "cpu"), ("ttgan", "ttgan-paper"), ("timegan", "timegan-paper"), ("ttgan", "tiny")):
        assert T.make_config(model, preset).model_args.get("sliced", 0.0) == 0.0, (model, preset)
    quick = experiment_config("quick")  # experiment B's CTTGAN trains from quick.gan: it has the term as well
    assert quick.gan.model_args["sliced"] == 1.0 and quick.timegan.model_args["sliced"] == 1.0
    assert experiment_config("paper").gan.model_args.get("sliced", 0.0) == 0.0  # the paper presets: the protocol's loss
