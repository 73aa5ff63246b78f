"""The fused GRU and LSTM (native loop over time, psg.models.fused_rnn) are nn.GRU and nn.LSTM: same outputs,
same gradients, same training."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import psg.models.fused_rnn as G
from _models_util import assert_same_training
from psg import _psg_io
from psg.gan import train as T
from psg.gan.data import load_windows
from psg.models.fused_rnn import use_fused_rnn
from psg.models.nets import RecurrentNet

CELLS = {"gru": torch.nn.GRU, "lstm": torch.nn.LSTM}


def _grads(rnn: torch.nn.Module, x: torch.Tensor, fused: bool) -> tuple[torch.Tensor, list[torch.Tensor]]:
    y = G.fused_sequence(rnn, x) if fused else rnn(x)[0]
    g = torch.autograd.grad((y * torch.linspace(-1, 1, y.numel()).view_as(y)).sum(), [x, *rnn.parameters()])
    return y.detach(), list(g)


@pytest.mark.parametrize("cell", CELLS)
@pytest.mark.parametrize("batch,steps,inp,hidden,layers", [(1, 1, 1, 1, 1), (5, 7, 3, 4, 2), (64, 24, 6, 24, 3)])
def test_outputs_and_gradients_match_torch(
    cell: str, batch: int, steps: int, inp: int, hidden: int, layers: int
) -> None:
    torch.manual_seed(0)
    rnn = CELLS[cell](inp, hidden, layers, batch_first=True)
    x = torch.randn(batch, steps, inp, requires_grad=True)
    assert G.fused_applies(rnn, x)
    (y_ref, g_ref), (y, g) = _grads(rnn, x, False), _grads(rnn, x, True)
    torch.testing.assert_close(y, y_ref, rtol=1e-5, atol=1e-6)
    for a, b in zip(g, g_ref):  # weight gradients are sums over B x T terms: rounding scales with their size
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5 * max(1.0, b.abs().max().item()))


@pytest.mark.parametrize("cell", CELLS)
def test_frozen_weights_pass_the_same_input_gradient_and_leave_the_weights_alone(cell: str) -> None:
    torch.manual_seed(2)
    rnn = CELLS[cell](3, 5, 2, batch_first=True)
    x = torch.randn(4, 6, 3, requires_grad=True)
    _, (dx_ref, *_) = _grads(rnn, x, False)
    with G.frozen_weights(rnn):
        y = G.fused_sequence(rnn, x)
    assert all(p.requires_grad for p in rnn.parameters())  # restored on leaving the block
    (y * torch.linspace(-1, 1, y.numel()).view_as(y)).sum().backward()
    torch.testing.assert_close(x.grad, dx_ref, rtol=1e-4, atol=1e-6)
    assert all(p.grad is None for p in rnn.parameters())


def test_per_step_keeps_time_major_memory_and_gives_the_layers_values() -> None:
    torch.manual_seed(3)
    rnn, head = torch.nn.GRU(3, 5, 2, batch_first=True), torch.nn.Linear(5, 2)
    h = G.fused_sequence(rnn, torch.randn(4, 6, 3))  # (B, T, H), a view of (T, B, H) memory
    assert not h.is_contiguous() and h.transpose(0, 1).is_contiguous()
    y = G.per_step(head, h)
    torch.testing.assert_close(y, head(h.contiguous()), rtol=1e-6, atol=1e-6)
    assert y.shape == (4, 6, 2) and y.transpose(0, 1).is_contiguous()  # the next fused net enters without a copy
    x = torch.randn(4, 6, 5)
    assert G.per_step(head, x).is_contiguous()  # batch-major input: the layer as it is


def test_frozen_weights_restores_requires_grad_after_an_error() -> None:
    rnn = torch.nn.GRU(2, 3, batch_first=True)
    rnn.bias_hh_l0.requires_grad_(False)  # a parameter frozen before stays frozen
    with pytest.raises(RuntimeError, match="inside the block"), G.frozen_weights(rnn):
        raise RuntimeError("inside the block")
    assert [p.requires_grad for p in rnn.parameters()] == [True, True, True, False]


@pytest.mark.parametrize("cell", CELLS)
def test_a_non_contiguous_input_is_taken_as_is(cell: str) -> None:
    torch.manual_seed(1)
    rnn = CELLS[cell](4, 6, 1, batch_first=True)
    x = torch.randn(8, 4, 5).transpose(1, 2)  # (8, 5, 4), not contiguous
    torch.testing.assert_close(G.fused_sequence(rnn, x), rnn(x)[0], rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("cell", CELLS)
def test_a_weight_changed_before_backward_is_caught_as_by_torch(cell: str) -> None:
    rnn = CELLS[cell](3, 4, 1, batch_first=True)
    y = G.fused_sequence(rnn, torch.randn(2, 5, 3))
    with torch.no_grad():
        rnn.weight_hh_l0.add_(1.0)  # what an optimiser step between forward and backward does
    with pytest.raises(RuntimeError, match="modified by an inplace operation"):
        y.sum().backward()


def test_where_it_does_not_apply_torch_runs() -> None:
    net = RecurrentNet(3, 4, 2, 2, "gru", sigmoid=False)
    x = torch.randn(2, 5, 3)
    assert G.fused_applies(net.rnn, x)
    assert not G.fused_applies(net.rnn, x.double())  # float64
    assert not G.fused_applies(torch.nn.GRU(3, 4), x)  # time-major
    assert G.fused_applies(torch.nn.LSTM(3, 4, batch_first=True), x)
    assert not G.fused_applies(torch.nn.LSTM(3, 4, batch_first=True, proj_size=2), x)
    assert not G.fused_applies(torch.nn.RNN(3, 4, batch_first=True), x)
    training_dropout = torch.nn.LSTM(3, 4, 2, batch_first=True, dropout=0.5)
    assert not G.fused_applies(training_dropout, x) and G.fused_applies(training_dropout.eval(), x)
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
    with pytest.raises(ValueError, match=r"gi must be \(T, B, 3H\)"):
        _psg_io.gru_forward(np.zeros((2, 12), np.float32), w_hh, b_hh)
    with pytest.raises(ValueError, match="C-contiguous float32"):
        _psg_io.gru_forward(np.zeros((3, 12, 2), np.float32).transpose(2, 0, 1), w_hh, b_hh)
    with pytest.raises(ValueError, match="C-contiguous float32"):  # Fortran order is contiguous too, and wrong
        _psg_io.gru_forward(np.asfortranarray(np.ones((2, 3, 12), np.float32)), w_hh, b_hh)
    with pytest.raises(ValueError, match="b_hh has 11 values"):
        _psg_io.gru_forward(np.zeros((2, 3, 12), np.float32), w_hh, b_hh[:11])
    with pytest.raises(TypeError):
        _psg_io.gru_forward(np.zeros((2, 3, 12), np.float64), w_hh, b_hh)
    out, trace = _psg_io.gru_forward(np.zeros((2, 3, 12), np.float32), w_hh, b_hh)
    assert out.shape == (2, 3, 4) and not out.any()  # zero gates from h_0 = 0 keep h at 0
    with pytest.raises(ValueError, match="dout has 5 values"):
        _psg_io.gru_backward(w_hh, b_hh, trace, np.zeros(5, np.float32))
    with pytest.raises(ValueError, match=r"gi must be \(T, B, 4H\)"):  # a GRU's 3H gates are not an LSTM's
        _psg_io.lstm_forward(np.zeros((2, 3, 12), np.float32)[..., :6], w_hh, b_hh)
    with pytest.raises(ValueError, match="w_hh has 48 values"):
        _psg_io.lstm_forward(np.zeros((2, 3, 16), np.float32), w_hh, np.zeros(16, np.float32))
    lw_hh, lb_hh = np.zeros((16, 4), np.float32), np.zeros(16, np.float32)
    out, trace = _psg_io.lstm_forward(np.zeros((2, 3, 16), np.float32), lw_hh, lb_hh)
    assert out.shape == (2, 3, 4) and not out.any()
    with pytest.raises(ValueError, match="dout has 5 values"):
        _psg_io.lstm_backward(lw_hh, lb_hh, trace, np.zeros(5, np.float32))
    with pytest.raises(TypeError):  # one cell's trace is not the other's
        _psg_io.lstm_backward(lw_hh, lb_hh, _psg_io.gru_forward(np.zeros((2, 3, 12), np.float32), w_hh, b_hh)[1], out)


@pytest.mark.parametrize("model", ["timegan", "ttgan"])
def test_training_with_the_fused_gru_gives_the_losses_of_nn_gru(model: str) -> None:
    data = load_windows("sines", 8)
    runs = {}
    for fused in (False, True):
        cfg = T.make_config(model, "tiny", data="memory", out="", seq_len=8, iterations=4, fused_gru=fused)
        tr = T.Trainer(cfg, data)
        runs[fused] = [tr.step()[2] for _ in range(12)], tr.model.state_dict()  # 4 steps of each phase
    assert_same_training(runs[False], runs[True])


def test_use_fused_rnn_switches_every_recurrent_net() -> None:
    tr = T.Trainer(
        T.make_config("timegan", "tiny", data="memory", out="", seq_len=8, fused_gru=False), load_windows("sines", 8)
    )
    nets = [m for m in tr.model.modules() if isinstance(m, RecurrentNet)]
    assert len(nets) == 5 and not any(n.fused for n in nets)
    use_fused_rnn(tr.model, True)
    assert all(n.fused for n in nets)


def test_training_the_inference_model_fused_gives_the_losses_of_nn_lstm() -> None:
    from psg.experiment.inference import InferenceTrainConfig, train_inference

    rng = np.random.default_rng(0)
    windows = rng.standard_normal((40, 12, 5)).astype(np.float32)
    windows[3, 4:7, 4] = np.nan  # a missing target (masked)
    runs = {}
    for fused in (False, True):
        cfg = InferenceTrainConfig(
            preset="quick", max_epochs=3, batches_per_epoch=4, batch_size=8, lr=3e-3, fast_step=fused, patience=99
        )
        res = train_inference(windows, [0, 1, 2], {"force": [3], "markers": [4]}, cfg)
        runs[fused] = [h["train_loss"] for h in res.history], res.model.state_dict()
    (ref, ref_w), (fast, fast_w) = runs[False], runs[True]
    assert fast == pytest.approx(ref, rel=1e-4)
    for k in ref_w:  # Adam's per-weight normalisation: see the GAN test above
        torch.testing.assert_close(fast_w[k], ref_w[k], rtol=1e-4, atol=3 * 3e-3 / 10)
