"""Self-attention as one native call on the CPU (``psg_nn::attention`` in Rust), forward and backward.

TTGAN's Transformers at the ``cpu`` width attend over 24 steps with 4 heads of 8 values. There each
head is a few thousand multiply-adds, and torch's attention kernels on a CPU (flash attention, or batched
products and a softmax) spend most of their time setting each head up: 1.5 ms forward and 2.4 ms
backward at B 64, T 24 on one thread, a fifth of a TTGAN training step. :class:`FusedAttention`
computes the same function, softmax(Q K^T / sqrt(d)) V per head (causal or not), in one call that walks
every window and head. ``tests/test_fused_attention.py`` holds it to
``torch.nn.functional.scaled_dot_product_attention``.

Used where it applies (:func:`fused_attention_applies`): float32 tensors on the CPU, heads of at most
``MAX_HEAD_DIM`` values (wider heads, as at ``ttgan-paper``, run as fast in torch), and where the native
module is built (a source tree on a GPU box has none: there torch's kernel runs, with the same results).
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

import torch
import torch.nn as nn

from psg.models.native import native_kernels

# The widest head the native kernel takes. Forward + backward on one thread against torch's: heads of 8
# at B 64, T 24 1.26 against 2.3-2.5 ms, of 16 1.8 against 2.2-2.4 ms; of 32 (ttgan-paper) on par at
# B 128-256 and 1.4x slower at B 64, T 50, where torch's per-head set-up no longer dominates.
MAX_HEAD_DIM = 16


def _native() -> ModuleType | None:
    """psg._psg_io if it is built with the attention kernel, else None."""
    return native_kernels("attention_forward")


def fused_attention_applies(qkv: torch.Tensor, heads: int) -> bool:
    """Whether :class:`FusedAttention` computes the attention of ``qkv`` (B, T, 3D) over ``heads`` here."""
    return (
        _native() is not None
        and qkv.device.type == "cpu"
        and qkv.dtype == torch.float32
        and qkv.shape[-1] // (3 * heads) <= MAX_HEAD_DIM
    )


class FusedAttention(torch.autograd.Function):
    """Multi-head self-attention from the input projection's output: qkv (B, T, 3D), [Q | K | V] on the
    last axis, head h at columns h·d..(h+1)·d of each third -> (B, T, D), heads side by side."""

    @staticmethod
    def forward(ctx: Any, qkv: torch.Tensor, heads: int, causal: bool) -> torch.Tensor:
        qkv = qkv.contiguous()
        y, ctx.trace = _native().attention_forward(qkv.detach().numpy(), heads, causal)
        # qkv is saved (not only the trace) so that autograd's version check sees an in-place change.
        ctx.save_for_backward(qkv)
        return torch.from_numpy(y)

    @staticmethod
    def backward(ctx: Any, dy: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        (qkv,) = ctx.saved_tensors
        dqkv = _native().attention_backward(ctx.trace, qkv.detach().numpy(), dy.detach().contiguous().numpy())
        return torch.from_numpy(dqkv), None, None


class FusedAttentionSwitch(nn.Module):
    """Base of the modules that can compute their attention with :class:`FusedAttention`. ``fused`` (on
    by default; :func:`use_fused_attention`) is a switch, not state: checkpoints are unchanged."""

    fused: bool = True


def use_fused_attention(model: nn.Module, enabled: bool) -> None:
    """Switch every attention inside ``model`` to the native kernel (True) or to torch's."""
    for m in model.modules():
        if isinstance(m, FusedAttentionSwitch):
            m.fused = enabled
