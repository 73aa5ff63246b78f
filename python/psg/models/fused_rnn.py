"""GRU and LSTM layers that run as one fused native call each on the CPU (``psg_nn`` in Rust).

PyTorch runs ``nn.GRU`` and ``nn.LSTM`` on a CPU one step at a time, about a dozen small operations
per step and layer plus their autograd records; at psg's widths (the GANs' 24 units, the quick
inference model's 32; batches of 32-128) that overhead is most of a training step.
:func:`fused_sequence` computes the same function of the same module's parameters (so checkpoints,
optimisers and CUDA are unaffected) with one native forward and one native backward call per layer.
``tests/test_fused_rnn.py`` holds it to the modules' outputs and gradients.

Used where it applies (:func:`fused_applies`): float32 tensors on the CPU, ``batch_first``
unidirectional layers with biases from a zero initial state, no dropout while training, no LSTM
projection, and no double backward (no psg loss needs one); and where the native module is built (a
source tree on a GPU box has none: there the module itself runs, with the same results).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from types import ModuleType
from typing import Any

import torch
import torch.nn as nn

from psg.models.native import native_kernels


def _native() -> ModuleType | None:
    """psg._psg_io if it is built and has the recurrent kernels (an older build has not), else None."""
    return native_kernels("lstm_forward")


def _input_projection(x: torch.Tensor, w_ih: torch.Tensor, b_ih: torch.Tensor) -> torch.Tensor:
    """W_ih x + b_ih of every step, (T, B, I) -> (T, B, G·H): one product, on all of torch's threads."""
    T, B, _ = x.shape
    return torch.addmm(b_ih, x.reshape(T * B, -1), w_ih.t()).view(T, B, -1)


def _recurrent(w_hh: torch.Tensor, b_hh: torch.Tensor) -> tuple[Any, Any]:
    """The recurrent weight and bias as contiguous numpy arrays (views, no copy when contiguous)."""
    return w_hh.detach().contiguous().numpy(), b_hh.detach().contiguous().numpy()


def _weight_grads(
    dgi: torch.Tensor,
    dgh: torch.Tensor,
    x: torch.Tensor,
    w_ih: torch.Tensor,
    out: torch.Tensor,
    needs: tuple[bool, ...],
) -> tuple[torch.Tensor | None, ...]:
    """(dx, dW_ih, dW_hh, db_ih, db_hh) from the gate gradients dgi, dgh (T·B, G·H) of the input and
    recurrent parts, each only where ``needs`` (the Function's ``needs_input_grad``) asks for it: a net
    whose weights a step does not move (:func:`frozen_weights`) skips the weight products."""
    T, B, H = out.shape
    dx = (dgi @ w_ih).view_as(x) if needs[0] else None
    dw_ih = dgi.t() @ x.reshape(T * B, -1) if needs[1] else None
    # h_prev of step t is the output of step t - 1, and h_0 = 0: step 0 adds nothing to dW_hh.
    dw_hh = dgh[B:].t() @ out[:-1].reshape((T - 1) * B, H) if needs[2] else None
    db_ih = dgi.sum(0) if needs[3] else None
    db_hh = dgh.sum(0) if needs[4] else None
    return dx, dw_ih, dw_hh, db_ih, db_hh


def _forward(
    ctx: Any,
    kernel: Any,
    x: torch.Tensor,
    w_ih: torch.Tensor,
    w_hh: torch.Tensor,
    b_ih: torch.Tensor,
    b_hh: torch.Tensor,
) -> torch.Tensor:
    """One layer's forward, x (T, B, I) -> output (T, B, H): the input projection (T, B, G·H), then the
    native loop ``kernel`` (``gru_forward`` or ``lstm_forward``), whose trace goes to ``ctx``."""
    gi = _input_projection(x, w_ih, b_ih)
    out, ctx.trace = kernel(gi.detach().numpy(), *_recurrent(w_hh, b_hh))
    out = torch.from_numpy(out)
    # Tensors are saved (not only the trace), so that autograd's version check catches a weight
    # changed in place between forward and backward (an optimiser step), as it does for torch's modules.
    ctx.save_for_backward(x, w_ih, w_hh, b_hh, out)
    return out


class FusedGRULayer(torch.autograd.Function):
    """One GRU layer, time-major: x (T, B, I) -> output (T, B, H), h_0 = 0.

    The matrix products with no dependence along time (the input projection forward; dx, dW_ih and
    dW_hh backward) are PyTorch's, on all its threads; only the loop over time is native. Time-major,
    every step's rows are one contiguous block, for the kernel and for the next layer.
    """

    @staticmethod
    def forward(
        ctx: Any, x: torch.Tensor, w_ih: torch.Tensor, w_hh: torch.Tensor, b_ih: torch.Tensor, b_hh: torch.Tensor
    ) -> torch.Tensor:
        return _forward(ctx, _native().gru_forward, x, w_ih, w_hh, b_ih, b_hh)

    @staticmethod
    def backward(ctx: Any, dout: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        x, w_ih, w_hh, b_hh, out = ctx.saved_tensors
        T, B, H = out.shape
        dgi, dgh = _native().gru_backward(*_recurrent(w_hh, b_hh), ctx.trace, dout.detach().contiguous().numpy())
        dgi = torch.from_numpy(dgi).view(T * B, 3 * H)  # dL/d(W_ih x + b_ih)
        dgh = torch.from_numpy(dgh).view(T * B, 3 * H)  # dL/d(W_hh h_prev + b_hh)
        return _weight_grads(dgi, dgh, x, w_ih, out, ctx.needs_input_grad)


class FusedLSTMLayer(torch.autograd.Function):
    """One LSTM layer, time-major: x (T, B, I) -> output (T, B, H), h_0 = c_0 = 0. Split as
    :class:`FusedGRULayer`."""

    @staticmethod
    def forward(
        ctx: Any, x: torch.Tensor, w_ih: torch.Tensor, w_hh: torch.Tensor, b_ih: torch.Tensor, b_hh: torch.Tensor
    ) -> torch.Tensor:
        return _forward(ctx, _native().lstm_forward, x, w_ih, w_hh, b_ih, b_hh)

    @staticmethod
    def backward(ctx: Any, dout: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        x, w_ih, w_hh, b_hh, out = ctx.saved_tensors
        T, B, H = out.shape
        da = _native().lstm_backward(*_recurrent(w_hh, b_hh), ctx.trace, dout.detach().contiguous().numpy())
        da = torch.from_numpy(da).view(T * B, 4 * H)  # dL/d(gates): the input and recurrent sides alike
        return _weight_grads(da, da, x, w_ih, out, ctx.needs_input_grad)


_LAYERS: dict[type, type[torch.autograd.Function]] = {nn.GRU: FusedGRULayer, nn.LSTM: FusedLSTMLayer}


def fused_applies(rnn: nn.Module, x: torch.Tensor) -> bool:
    """Whether :func:`fused_sequence` computes ``rnn(x)[0]`` here (else use ``rnn`` itself)."""
    return (
        _native() is not None
        and type(rnn) in _LAYERS
        and x.device.type == "cpu"
        and x.dtype == torch.float32
        and rnn.batch_first
        and rnn.bias
        and not rnn.bidirectional
        and getattr(rnn, "proj_size", 0) == 0
        and (rnn.dropout == 0 or not rnn.training)
    )


def fused_sequence(rnn: nn.GRU | nn.LSTM, x: torch.Tensor) -> torch.Tensor:
    """The output sequence of ``rnn(x)[0]`` (B, T, H) with every layer fused; zero initial state.

    The result is a transposed view of time-major memory, not a copy: :func:`per_step` applies a
    per-step layer to it without one, and an input in that order (the output of another fused net)
    enters without one.
    """
    layer = _LAYERS[type(rnn)]
    h = x.transpose(0, 1).contiguous()  # (T, B, I): the layers work time-major (no copy if x is a view)
    for k in range(rnn.num_layers):
        w = [getattr(rnn, f"{name}_l{k}") for name in ("weight_ih", "weight_hh", "bias_ih", "bias_hh")]
        h = layer.apply(h, *w)  # (T, B, I or H) -> (T, B, H)
    return h.transpose(0, 1)  # (B, T, H), a view


def per_step(layer: nn.Module, h: torch.Tensor) -> torch.Tensor:
    """``layer(h)`` for a layer that acts on each step alone (a Linear), h (B, T, H) -> (B, T, O).

    An h that is a view of time-major memory (:func:`fused_sequence`) is fed time-major and the result
    is a view in the same order: ``layer(h)`` itself would first copy h into batch-major order.
    """
    if h.dim() == 3 and not h.is_contiguous() and h.transpose(0, 1).is_contiguous():
        return layer(h.transpose(0, 1)).transpose(0, 1)
    return layer(h)


class FusedRecurrent(nn.Module):
    """Base of the modules that hold a recurrent stack ``self.rnn`` (``nn.GRU`` or ``nn.LSTM``) and run
    it fused where that applies. ``fused`` (on by default; :func:`use_fused_rnn`) is a switch, not
    state: checkpoints hold only the stack's own parameters, so a model loads and runs either way."""

    rnn: nn.GRU | nn.LSTM
    fused: bool = True

    def run_rnn(self, x: torch.Tensor) -> torch.Tensor:
        """``self.rnn(x)[0]``: (B, T, I) -> (B, T, hidden), from a zero initial state; fused, a view of
        time-major memory (apply per-step layers with :func:`per_step`)."""
        if self.fused and fused_applies(self.rnn, x):
            return fused_sequence(self.rnn, x)
        return self.rnn(x)[0]


@contextlib.contextmanager
def frozen_weights(*modules: nn.Module) -> Iterator[None]:
    """Record the forward passes inside the block without the modules' parameters in the graph.

    For a step that moves other nets' weights and only passes a gradient *through* these modules (the
    generator step through the discriminator, for example): ``backward(inputs=...)`` would discard
    their weight gradients, but a custom autograd Function (the fused layers) still computes them;
    frozen, it skips those products. The gradient reaching the inputs is unchanged.
    """
    params = [p for m in modules for p in m.parameters() if p.requires_grad]
    for p in params:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p in params:
            p.requires_grad_(True)


def use_fused_rnn(model: nn.Module, enabled: bool) -> None:
    """Switch every :class:`FusedRecurrent` inside ``model`` to the fused layers (True) or to torch's."""
    for m in model.modules():
        if isinstance(m, FusedRecurrent):
            m.fused = enabled
