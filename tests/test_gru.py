"""The fused GRU (native loop over time, psg.models.gru) is nn.GRU: same outputs, same gradients."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import psg.models.gru as G
from psg import _psg_io
from psg.gan import train as T
from psg.gan.data import load_windows
from psg.models.nets import RecurrentNet, use_fused_gru


def _grads(rnn: torch.nn.GRU, x: torch.Tensor, fused: bool) -> tuple[torch.Tensor, list[torch.Tensor]]:
    y = G.gru_sequence(rnn, x) if fused else rnn(x)[0]
    g = torch.autograd.grad((y * torch.linspace(-1, 1, y.numel()).view_as(y)).sum(), [x, *rnn.parameters()])
    return y.detach(), list(g)


@pytest.mark.parametrize("batch,steps,inp,hidden,layers", [(1, 1, 1, 1, 1), (5, 7, 3, 4, 2), (64, 24, 6, 24, 3)])
def test_outputs_and_gradients_match_nn_gru(batch: int, steps: int, inp: int, hidden: int, layers: int) -> None:
    torch.manual_seed(0)
    rnn = torch.nn.GRU(inp, hidden, layers, batch_first=True)
    x = torch.randn(batch, steps, inp, requires_grad=True)
    assert G.fused_applies(rnn, x)
    (y_ref, g_ref), (y, g) = _grads(rnn, x, False), _grads(rnn, x, True)
    torch.testing.assert_close(y, y_ref, rtol=1e-5, atol=1e-6)
    for a, b in zip(g, g_ref):  # weight gradients are sums over B x T terms: rounding scales with their size
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5 * max(1.0, b.abs().max().item()))


def test_a_non_contiguous_input_is_taken_as_is() -> None:
    torch.manual_seed(1)
    rnn = torch.nn.GRU(4, 6, 1, batch_first=True)
    x = torch.randn(8, 4, 5).transpose(1, 2)  # (8, 5, 4), not contiguous
    torch.testing.assert_close(G.gru_sequence(rnn, x), rnn(x)[0], rtol=1e-5, atol=1e-6)


def test_a_weight_changed_before_backward_is_caught_as_with_nn_gru() -> None:
    rnn = torch.nn.GRU(3, 4, 1, batch_first=True)
    y = G.gru_sequence(rnn, torch.randn(2, 5, 3))
    with torch.no_grad():
        rnn.weight_hh_l0.add_(1.0)  # what an optimiser step between forward and backward does
    with pytest.raises(RuntimeError, match="modified by an inplace operation"):
        y.sum().backward()


def test_where_it_does_not_apply_nn_gru_runs() -> None:
    net = RecurrentNet(3, 4, 2, 2, "gru", sigmoid=False)
    x = torch.randn(2, 5, 3)
    assert G.fused_applies(net.rnn, x)
    assert not G.fused_applies(net.rnn, x.double())  # float64
    assert not G.fused_applies(torch.nn.GRU(3, 4), x)  # time-major
    assert not G.fused_applies(torch.nn.LSTM(3, 4, batch_first=True), x)
    assert not G.fused_applies(torch.nn.GRU(3, 4, batch_first=True, bidirectional=True), x)


def test_without_the_native_module_recurrent_nets_fall_back(monkeypatch: pytest.MonkeyPatch) -> None:
    net = RecurrentNet(3, 4, 2, 2, "gru", sigmoid=True)
    x = torch.randn(2, 5, 3)
    fused = net(x)
    monkeypatch.setattr(G, "_native", lambda: None)  # a source tree without the build
    assert not G.fused_applies(net.rnn, x)
    torch.testing.assert_close(net(x), fused, rtol=1e-5, atol=1e-6)


def test_the_native_calls_refuse_bad_arrays_with_value_errors() -> None:
    w_hh, b_hh = np.zeros((12, 4), np.float32), np.zeros(12, np.float32)
    with pytest.raises(ValueError, match=r"gi must be \(B, T, 3H\)"):
        _psg_io.gru_forward(np.zeros((2, 12), np.float32), w_hh, b_hh)
    with pytest.raises(ValueError, match="C-contiguous float32"):
        _psg_io.gru_forward(np.zeros((2, 12, 3), np.float32).transpose(0, 2, 1), w_hh, b_hh)
    with pytest.raises(ValueError, match="b_hh has 11 values"):
        _psg_io.gru_forward(np.zeros((2, 3, 12), np.float32), w_hh, b_hh[:11])
    with pytest.raises(TypeError):
        _psg_io.gru_forward(np.zeros((2, 3, 12), np.float64), w_hh, b_hh)
    out, trace = _psg_io.gru_forward(np.zeros((2, 3, 12), np.float32), w_hh, b_hh)
    assert out.shape == (2, 3, 4) and not out.any()  # zero gates from h_0 = 0 keep h at 0
    with pytest.raises(ValueError, match="dout has 5 values"):
        _psg_io.gru_backward(w_hh, b_hh, trace, np.zeros(5, np.float32))


@pytest.mark.parametrize("model", ["timegan", "ttgan"])
def test_training_with_the_fused_gru_gives_the_losses_of_nn_gru(model: str) -> None:
    data = load_windows("sines", 8)
    runs = {}
    for fused in (False, True):
        cfg = T.make_config(model, "tiny", data="memory", out="", seq_len=8, iterations=4, fused_gru=fused)
        tr = T.Trainer(cfg, data)
        runs[fused] = [tr.step()[2] for _ in range(12)], tr.model.state_dict()  # 4 steps of each phase
    (ref, ref_w), (fast, fast_w) = runs[False], runs[True]
    for a, b in zip(ref, fast):
        for k in a:
            assert float(b[k]) == pytest.approx(float(a[k]), rel=1e-4, abs=1e-6), k
    # Adam normalises each gradient, so rounding differences in near-zero gradients (a bias) can move a
    # weight by a fraction of one step (lr 1e-3; CI saw 1.2e-4 after 12 steps); a real difference would be
    # whole steps, and the losses above already agree to 1e-4.
    for k in ref_w:
        torch.testing.assert_close(fast_w[k], ref_w[k], rtol=1e-4, atol=3e-4)


def test_use_fused_gru_switches_every_recurrent_net() -> None:
    tr = T.Trainer(
        T.make_config("timegan", "tiny", data="memory", out="", seq_len=8, fused_gru=False), load_windows("sines", 8)
    )
    nets = [m for m in tr.model.modules() if isinstance(m, RecurrentNet)]
    assert len(nets) == 5 and not any(n.fused for n in nets)
    use_fused_gru(tr.model, True)
    assert all(n.fused for n in nets)
