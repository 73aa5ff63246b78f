"""Building blocks shared by TimeGAN, TTGAN and CTTGAN.

Two kinds of per-time-step sequence networks:

* :class:`RecurrentNet`: stacked GRU/LSTM (tanh) followed by a per-step dense layer. Every TimeGAN net
  and TTGAN's generator, supervisor and discriminator are one of these.
* :class:`TransformerNet`: TTGAN's embedder and recovery, a post-LN Transformer encoder with fixed
  sinusoidal position embeddings and no dropout; no mask (the authors'), or a causal one (``causal``).

Shapes: B batch, T time steps, I input width, O output width, D d_model.
"""

from __future__ import annotations

import math

import torch
import torch.nn as nn
import torch.nn.functional as F

from psg.models.fused_attention import FusedAttention, FusedAttentionSwitch, fused_attention_applies
from psg.models.fused_rnn import FusedRecurrent, per_step

CELLS = ("gru", "lstm")


class RecurrentNet(FusedRecurrent):
    """``num_layers`` x GRU/LSTM(hidden) -> Linear(out) at every step, optionally squashed by a sigmoid.

    On the CPU the layers run through the native kernels of :mod:`psg.models.fused_rnn` (the same
    function of the same parameters, several times faster per step) unless ``fused`` is False.
    """

    def __init__(self, in_dim: int, hidden: int, out_dim: int, num_layers: int, cell: str, sigmoid: bool):
        super().__init__()
        if cell not in CELLS:
            raise ValueError(f"cell must be one of {CELLS}, got {cell!r}")
        rnn_cls = nn.GRU if cell == "gru" else nn.LSTM
        self.rnn = rnn_cls(in_dim, hidden, num_layers=num_layers, batch_first=True)
        self.head = nn.Linear(hidden, out_dim)
        self.sigmoid = sigmoid

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.run_rnn(x)  # (B, T, I) -> (B, T, hidden)
        y = per_step(self.head, h)  # (B, T, O); fused, still time-major in memory
        return torch.sigmoid(y) if self.sigmoid else y


def sinusoidal_positions(length: int, d_model: int) -> torch.Tensor:
    """Fixed Vaswani et al. position table, sin on even and cos on odd channels: (length, d_model)."""
    pos = torch.arange(length, dtype=torch.float32)[:, None]  # (T, 1)
    rate = torch.exp(-math.log(10000.0) * (torch.arange(0, d_model, 2, dtype=torch.float32) / d_model))
    table = torch.zeros(length, d_model)
    table[:, 0::2] = torch.sin(pos * rate)
    table[:, 1::2] = torch.cos(pos * rate[: d_model // 2])
    return table


class SelfAttention(FusedAttentionSwitch):
    """Multi-head self-attention: over all steps (the authors'), or with ``causal`` over steps <= t only.

    On the CPU it runs as one native call (:mod:`psg.models.fused_attention`; the same function) unless
    ``fused`` is False.
    """

    def __init__(self, d_model: int, n_heads: int, causal: bool = False):
        super().__init__()
        if d_model % n_heads:
            raise ValueError(f"d_model {d_model} is not divisible by n_heads {n_heads}")
        self.n_heads = n_heads
        self.causal = causal
        self.qkv = nn.Linear(d_model, 3 * d_model)
        self.proj = nn.Linear(d_model, d_model)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        B, T, D = x.shape
        qkv = self.qkv(x)  # (B, T, 3D)
        if self.fused and fused_attention_applies(qkv, self.n_heads):
            return self.proj(FusedAttention.apply(qkv, self.n_heads, self.causal))  # (B, T, D)
        q, k, v = qkv.split(D, dim=2)  # 3 x (B, T, D)
        q, k, v = (t.view(B, T, self.n_heads, D // self.n_heads).transpose(1, 2) for t in (q, k, v))  # (B, nh, T, hd)
        y = F.scaled_dot_product_attention(q, k, v, is_causal=self.causal)  # (B, nh, T, hd)
        return self.proj(y.transpose(1, 2).reshape(B, T, D))  # (B, T, D)


class Block(nn.Module):
    """Post-LN encoder block as in the authors' Keras code: x = LN(x + MHA(x)); x = LN(x + FFN(x))."""

    def __init__(self, d_model: int, n_heads: int, d_ff: int, causal: bool = False):
        super().__init__()
        self.attn = SelfAttention(d_model, n_heads, causal)
        self.ln1 = nn.LayerNorm(d_model, eps=1e-6)
        # The authors' feed-forward is a 1x1 Conv1D, i.e. the same Linear applied at every step.
        self.ffn = nn.Sequential(nn.Linear(d_model, d_ff), nn.ReLU(), nn.Linear(d_ff, d_model))
        self.ln2 = nn.LayerNorm(d_model, eps=1e-6)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.ln1(x + self.attn(x))  # (B, T, D)
        return self.ln2(x + self.ffn(x))  # (B, T, D)


class TransformerNet(nn.Module):
    """Linear(in -> d_model) + sinusoidal positions -> n_blocks post-LN blocks -> Linear(out) -> sigmoid."""

    def __init__(
        self,
        in_dim: int,
        out_dim: int,
        seq_len: int,
        d_model: int,
        n_blocks: int,
        n_heads: int,
        d_ff: int,
        causal: bool = False,
    ):
        super().__init__()
        self.inp = nn.Linear(in_dim, d_model)
        self.register_buffer("pos", sinusoidal_positions(seq_len, d_model), persistent=False)  # (T, D)
        self.blocks = nn.ModuleList(Block(d_model, n_heads, d_ff, causal) for _ in range(n_blocks))
        self.head = nn.Linear(d_model, out_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        T = x.shape[1]
        if T > self.pos.shape[0]:
            raise ValueError(f"window of {T} steps is longer than the model's seq_len {self.pos.shape[0]}")
        h = self.inp(x) + self.pos[:T]  # (B, T, I) -> (B, T, D)
        for block in self.blocks:
            h = block(h)  # (B, T, D)
        return torch.sigmoid(self.head(h))  # (B, T, O)
