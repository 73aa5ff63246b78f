"""Shapes, finite losses and the TimeGAN objective's details, for every model (tiny configs)."""

from __future__ import annotations

import pytest
import torch

from psg.models import build_model
from psg.models.timegan import MODES, bce

TINY = dict(hidden=8, d_model=16, n_blocks=1, n_heads=2, d_ff=32, seq_len=8, n_features=3)


def _model(name: str, cell: str = "gru"):
    torch.manual_seed(0)
    return build_model(name, cell=cell, n_labels=3 if name == "cttgan" else 0, **TINY)


@pytest.mark.parametrize("name", ["timegan", "ttgan", "cttgan"])
@pytest.mark.parametrize("cell", ["gru", "lstm"])
def test_every_loss_is_finite_and_sampling_has_the_data_shape(name: str, cell: str) -> None:
    m = _model(name, cell)
    x, z = torch.rand(4, 8, 3), torch.rand(4, 8, 3)
    c = torch.tensor([0, 1, 2, 0]) if name == "cttgan" else None
    assert m.embedder(x).shape == (4, 8, 8)
    assert m.recovery(m.embedder(x)).shape == (4, 8, 3)
    assert m.discriminate(m.embedder(x), c).shape == (4, 8, 1)
    for mode in MODES:
        loss, parts = m(mode, x, z, c)
        assert loss.ndim == 0 and torch.isfinite(loss), mode
        assert all(v == v for v in parts.values())
    out = m.sample(5, None if c is None else torch.tensor([0, 1, 2, 1, 0]))
    assert out.shape == (5, 8, 3) and ((out > 0) & (out < 1)).all()  # recovery ends in a sigmoid


def test_ttgan_paper_defaults() -> None:
    m = build_model("ttgan", n_features=6)
    cfg = m.cfg
    assert (cfg.d_model, cfg.n_blocks, cfg.n_heads, cfg.d_ff, cfg.hidden, cfg.cell, cfg.seq_len) == (
        256,
        3,
        8,
        512,
        24,
        "gru",
        50,
    )
    assert len(m.embedder.blocks) == 3 and m.supervisor.rnn.num_layers == 2 and m.generator.rnn.num_layers == 3


@pytest.mark.parametrize("causal", [False, True])
def test_a_causal_embedder_never_sees_later_steps_and_the_default_does(causal: bool) -> None:
    torch.manual_seed(0)
    m = build_model("ttgan", causal=causal, **TINY)
    x = torch.rand(2, 8, 3)
    later = x.clone()
    later[:, 5:] = torch.rand(2, 3, 3)  # change steps 5..7 only
    h, h_later = m.embedder(x), m.embedder(later)
    assert torch.allclose(h[:, :5], h_later[:, :5], atol=1e-6) == causal  # the mask, or the authors' whole window
    assert not torch.allclose(h[:, 5:], h_later[:, 5:])


def test_conditional_model_needs_its_label_and_unconditional_refuses_labels() -> None:
    m = _model("cttgan")
    with pytest.raises(ValueError, match="conditional"):
        m("generator", torch.rand(2, 8, 3), torch.rand(2, 8, 3), None)
    with pytest.raises(ValueError, match="unconditional"):
        build_model("ttgan", n_labels=2, **TINY)
    # The label really reaches the generator: same noise, different label, different output.
    z = torch.rand(1, 8, 3)
    assert not torch.allclose(m.generate_latent(z, torch.tensor([0])), m.generate_latent(z, torch.tensor([1])))


class _NextStep(torch.nn.Module):
    """A perfect one-step-ahead supervisor: its output at t is the input at t + 1."""

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        return torch.cat([h[:, 1:], h[:, -1:]], dim=1)


def test_supervised_loss_compares_prediction_at_t_with_latent_at_t_plus_1() -> None:
    m = _model("timegan")
    h = torch.rand(4, 8, 8)
    m.supervisor = _NextStep()
    assert m.supervised_mse(h).item() == 0.0  # the authors' unshifted form would not be 0 here
    m.supervisor = torch.nn.Identity()
    assert m.supervised_mse(h).item() == pytest.approx(torch.mean((h[:, 1:] - h[:, :-1]) ** 2).item())


def test_bce_works_on_logits_without_clipping() -> None:
    # A probability BCE on a linear output (the authors' bug) clips at about -log(1e-7) = 16.1.
    assert bce(torch.tensor([[-100.0]]), 1.0).item() == pytest.approx(100.0, rel=1e-4)
    logit = torch.tensor([[-100.0]], requires_grad=True)
    bce(logit, 1.0).backward()
    assert logit.grad.item() == pytest.approx(-1.0)


def test_class_moments_equal_plain_moments_when_off_and_penalise_swapped_labels() -> None:
    m = _model("cttgan")
    c = torch.tensor([0, 0, 1, 1])
    x = torch.cat([torch.zeros(2, 8, 3), torch.ones(2, 8, 3)])
    swapped = torch.cat([torch.ones(2, 8, 3), torch.zeros(2, 8, 3)])
    assert m.moments(swapped, x, c).item() > 0.9  # per label the means are 1 apart
    m.cfg.class_moments = False
    assert m.moments(swapped, x, c).item() == pytest.approx(0.0, abs=1e-6)  # pooled, the swap is invisible
