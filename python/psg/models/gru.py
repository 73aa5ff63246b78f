"""A GRU whose layers run as one fused native call each on the CPU (``psg_nn`` in Rust).

PyTorch runs ``nn.GRU`` on a CPU one step at a time, about a dozen small operations per step and
layer plus their autograd records; at TimeGAN's widths (24 units, batches of 64-128) that overhead is
most of a training step. :func:`gru_sequence` computes the same function of the same ``nn.GRU``
parameters (so checkpoints, optimisers and CUDA are unaffected) with one native forward and one
native backward call per layer. ``tests/test_gru.py`` holds it to ``nn.GRU``'s outputs and gradients.

Used where it applies: float32 tensors on the CPU, ``batch_first`` GRUs from a zero initial state,
no dropout, unidirectional, and no double backward (no TimeGAN loss needs one); and where the native
module is built (a source tree on a GPU box has none: there ``nn.GRU`` runs, with the same results).
"""

from __future__ import annotations

import functools
from types import ModuleType
from typing import Any

import torch
import torch.nn as nn


@functools.cache
def _native() -> ModuleType | None:
    """psg._psg_io if it is built and has the kernel (an older build has not), else None."""
    try:
        from psg import _psg_io
    except ImportError:
        return None
    return _psg_io if hasattr(_psg_io, "gru_forward") else None


class FusedGRULayer(torch.autograd.Function):
    """One layer: x (B, T, I) -> output (B, T, H), h_0 = 0.

    The matrix products with no dependence along time (the input projection forward; dx, dW_ih and
    dW_hh backward) are PyTorch's, on all its threads; only the loop over time is native.
    """

    @staticmethod
    def forward(
        ctx: Any, x: torch.Tensor, w_ih: torch.Tensor, w_hh: torch.Tensor, b_ih: torch.Tensor, b_hh: torch.Tensor
    ) -> torch.Tensor:
        B, T, _ = x.shape
        gi = torch.addmm(b_ih, x.reshape(B * T, -1), w_ih.t()).view(B, T, -1)  # (B, T, 3H)
        w_hh_c, b_hh_c = w_hh.detach().contiguous(), b_hh.detach().contiguous()
        native = _native()
        assert native is not None, "fused_applies() is False without the native module"
        out, trace = native.gru_forward(gi.detach().numpy(), w_hh_c.numpy(), b_hh_c.numpy())
        out = torch.from_numpy(out)  # (B, T, H)
        ctx.trace, ctx.native = trace, native
        # Tensors are saved (not only the trace), so that autograd's version check catches a weight
        # changed in place between forward and backward (an optimiser step), as it does for nn.GRU.
        ctx.save_for_backward(x, w_ih, w_hh, b_hh, out)
        return out

    @staticmethod
    def backward(ctx: Any, dout: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        x, w_ih, w_hh, b_hh, out = ctx.saved_tensors
        B, T, H = out.shape
        w_hh_c, b_hh_c = w_hh.detach().contiguous(), b_hh.detach().contiguous()
        dgi, dgh = ctx.native.gru_backward(
            w_hh_c.numpy(), b_hh_c.numpy(), ctx.trace, dout.detach().contiguous().numpy()
        )
        dgi = torch.from_numpy(dgi).view(B * T, 3 * H)  # dL/d(W_ih x + b_ih)
        dgh = torch.from_numpy(dgh).view(B * T, 3 * H)  # dL/d(W_hh h_prev + b_hh)
        h_prev = torch.cat([out.new_zeros(B, 1, H), out[:, :-1]], dim=1).reshape(B * T, H)
        dx = (dgi @ w_ih).view_as(x) if ctx.needs_input_grad[0] else None
        return dx, dgi.t() @ x.reshape(B * T, -1), dgh.t() @ h_prev, dgi.sum(0), dgh.sum(0)


def fused_applies(rnn: nn.Module, x: torch.Tensor) -> bool:
    """Whether :func:`gru_sequence` computes ``rnn(x)[0]`` here (else use ``rnn`` itself)."""
    return (
        _native() is not None
        and isinstance(rnn, nn.GRU)
        and x.device.type == "cpu"
        and x.dtype == torch.float32
        and rnn.batch_first
        and rnn.bias
        and not rnn.bidirectional
        and (rnn.dropout == 0 or not rnn.training)
    )


def gru_sequence(rnn: nn.GRU, x: torch.Tensor) -> torch.Tensor:
    """The output sequence of ``rnn(x)[0]`` (B, T, H) with every layer fused; h_0 = 0."""
    for k in range(rnn.num_layers):
        w = [getattr(rnn, f"{name}_l{k}") for name in ("weight_ih", "weight_hh", "bias_ih", "bias_hh")]
        x = FusedGRULayer.apply(x, *w)  # (B, T, I or H) -> (B, T, H)
    return x
