"""The fused self-attention (one native call, psg.models.fused_attention) is torch's
scaled_dot_product_attention: same outputs, same gradients, same training."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F

import psg.models.fused_attention as A
from _models_util import assert_same_training, labelled_levels
from psg import _psg_io
from psg.gan import train as T
from psg.gan.data import load_windows
from psg.models.nets import SelfAttention


def _torch_attention(qkv: torch.Tensor, heads: int, causal: bool) -> torch.Tensor:
    B, T_, D3 = qkv.shape
    D = D3 // 3
    q, k, v = (t.view(B, T_, heads, D // heads).transpose(1, 2) for t in qkv.split(D, dim=2))
    return F.scaled_dot_product_attention(q, k, v, is_causal=causal).transpose(1, 2).reshape(B, T_, D)


def _output_and_grad(qkv: torch.Tensor, heads: int, causal: bool, fused: bool) -> tuple[torch.Tensor, torch.Tensor]:
    x = qkv.clone().requires_grad_(True)
    y = A.FusedAttention.apply(x, heads, causal) if fused else _torch_attention(x, heads, causal)
    (g,) = torch.autograd.grad((y * torch.linspace(-1, 1, y.numel()).view_as(y)).sum(), [x])
    return y.detach(), g


@pytest.mark.parametrize("causal", [False, True])
@pytest.mark.parametrize("batch,steps,heads,head_dim", [(1, 1, 1, 1), (3, 7, 3, 5), (64, 24, 4, 8), (2, 50, 2, 16)])
def test_outputs_and_gradients_match_torch(batch: int, steps: int, heads: int, head_dim: int, causal: bool) -> None:
    qkv = 2 * torch.randn(batch, steps, 3 * heads * head_dim, generator=torch.Generator().manual_seed(0))
    y, g = _output_and_grad(qkv, heads, causal, fused=True)
    y_ref, g_ref = _output_and_grad(qkv, heads, causal, fused=False)
    # sharp softmaxes (scores up to ~30): both are float32, summed in different orders
    torch.testing.assert_close(y, y_ref, rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(g, g_ref, rtol=1e-4, atol=1e-4)


def test_its_float32_error_is_torchs() -> None:
    """Against float64 torch, the native kernel's worst error is about float32 torch's."""
    qkv = 3 * torch.randn(16, 24, 3 * 32, generator=torch.Generator().manual_seed(1))
    y64, g64 = _output_and_grad(qkv.double(), 4, False, fused=False)
    errors = {}
    for fused in (True, False):
        y, g = _output_and_grad(qkv, 4, False, fused=fused)
        errors[fused] = ((y.double() - y64).abs().max().item(), (g.double() - g64).abs().max().item())
    for mine, torchs in zip(errors[True], errors[False]):
        assert mine < 4 * torchs + 1e-7, errors


@pytest.mark.parametrize("model", ["ttgan", "cttgan"])
def test_training_with_the_fused_attention_gives_the_losses_of_torch(model: str) -> None:
    data, seq_len = (labelled_levels(), 6) if model == "cttgan" else (load_windows("sines", 8), 8)
    runs = {}
    for fused in (False, True):
        cfg = T.make_config(model, "tiny", data="memory", out="", seq_len=seq_len, iterations=4, fused_attention=fused)
        tr = T.Trainer(cfg, data)
        assert all(m.fused == fused for m in tr.model.modules() if isinstance(m, SelfAttention))
        runs[fused] = [tr.step()[2] for _ in range(12)], tr.model.state_dict()  # 4 steps of each phase
    assert_same_training(runs[False], runs[True])


def test_where_it_does_not_apply_torch_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    qkv = torch.randn(2, 5, 3 * 8)
    assert A.fused_attention_applies(qkv, 2)
    assert not A.fused_attention_applies(qkv.double(), 2)
    assert not A.fused_attention_applies(torch.randn(2, 5, 3 * 64), 2)  # heads of 32: torch's kernel is as fast
    attn = SelfAttention(8, 2, causal=True)
    x = torch.randn(2, 5, 8)
    fused = attn(x)
    monkeypatch.setattr(A, "native_kernels", lambda name: None)  # a source tree without the build
    assert not A.fused_attention_applies(qkv, 2)
    torch.testing.assert_close(attn(x), fused, rtol=1e-5, atol=1e-6)


def test_a_changed_input_between_forward_and_backward_is_refused() -> None:
    qkv = torch.randn(2, 5, 24, requires_grad=True)
    h = qkv * 1.0
    y = A.FusedAttention.apply(h, 2, False)
    with torch.no_grad():
        h.add_(1.0)
    with pytest.raises(RuntimeError, match="modified by an inplace operation"):
        y.sum().backward()


def test_the_native_calls_refuse_bad_arrays_with_value_errors() -> None:
    with pytest.raises(ValueError, match=r"qkv must be \(B, T, 3D\) with D divisible by heads=4"):
        _psg_io.attention_forward(np.zeros((2, 3, 18), np.float32), 4)
    with pytest.raises(ValueError, match=r"qkv must be \(B, T, 3D\)"):
        _psg_io.attention_forward(np.zeros((2, 18), np.float32), 2)
    with pytest.raises(ValueError, match="heads=0"):
        _psg_io.attention_forward(np.zeros((2, 3, 18), np.float32), 0)
    with pytest.raises(ValueError, match="C-contiguous float32"):  # Fortran order: contiguous, and wrong
        _psg_io.attention_forward(np.zeros((18, 3, 2), np.float32).transpose(2, 1, 0), 2)
    with pytest.raises(ValueError, match="C-contiguous float32"):
        _psg_io.attention_forward(np.zeros((2, 3, 36), np.float32)[..., ::2], 2)
    with pytest.raises(TypeError):
        _psg_io.attention_forward(np.zeros((2, 3, 18), np.float64), 2)
    with pytest.raises(ValueError, match="must all be > 0"):
        _psg_io.attention_forward(np.zeros((0, 3, 18), np.float32), 2)
    qkv = np.zeros((2, 3, 18), np.float32)
    y, trace = _psg_io.attention_forward(qkv, 2, causal=True)
    assert y.shape == (2, 3, 6) and not y.any()  # V = 0
    with pytest.raises(ValueError, match="dy has 5 values"):
        _psg_io.attention_backward(trace, qkv, np.zeros(5, np.float32))
    with pytest.raises(ValueError, match="qkv has 18 values"):
        _psg_io.attention_backward(trace, qkv[:1, :1], np.zeros((2, 3, 6), np.float32))
    with pytest.raises(TypeError):  # a GRU's trace is not an attention's
        _psg_io.attention_backward(
            _psg_io.gru_forward(
                np.zeros((2, 3, 12), np.float32), np.zeros((12, 4), np.float32), np.zeros(12, np.float32)
            )[1],
            qkv,
            np.zeros((2, 3, 6), np.float32),
        )
