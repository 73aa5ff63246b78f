"""An exponential moving average (EMA) of the weights that make samples: generator, supervisor, recovery.

A GAN's generator does not settle: from one step to the next its samples circle around a good model.
The average of its recent weights is a steadier and usually better generator than any one of them
(Yazici et al., "The Unusual Effectiveness of Averaging in GAN Training", ICLR 2019). Training is not
changed: the average is a shadow copy, updated after joint iteration n (0, 1, ...) as

    shadow <- d * shadow + (1 - d) * weights,   d = min(decay, (1 + n) / (10 + n))

The warm-up of d (TensorFlow's ``ExponentialMovingAverage`` with ``num_updates``) keeps a short run's
average from being mostly its first joint weights: it spans about the last tenth of the steps until
that reaches the 1 / (1 - decay) steps of the full decay (1 000 at 0.999, from step 9 000 or so). The
quality score, ``best.pt`` and everything sampled from it use the shadow. The recovery is
averaged with the generator and supervisor, so the decoder belongs to the same moment as the latents
it decodes.
"""

from __future__ import annotations

import contextlib
from typing import Iterator

import torch
import torch.nn as nn

SAMPLING_NETS = ("generator", "supervisor", "recovery")  # X^ = r(s(g(Z)))


class WeightAverage:
    """The shadow weights of :data:`SAMPLING_NETS`, keyed like the model's ``state_dict``."""

    def __init__(self, model: nn.Module, decay: float):
        if not 0.0 < decay < 1.0:
            raise ValueError(f"EMA decay must lie in (0, 1), got {decay}")
        self.decay = decay
        averaged = [(n, p) for n, p in model.named_parameters() if n.split(".", 1)[0] in SAMPLING_NETS]
        self.names = [n for n, _ in averaged]
        self.params = [p for _, p in averaged]
        self.shadow: list[torch.Tensor] | None = None  # None until the first update (the joint phase)

    @torch.no_grad()
    def update(self, n: int) -> None:
        """The average after update number ``n`` (0-based); the first call starts it at the weights."""
        live = [p.detach() for p in self.params]
        if self.shadow is None:
            self.shadow = [p.clone() for p in live]
        else:
            torch._foreach_lerp_(self.shadow, live, 1.0 - self.decay_at(n))

    def decay_at(self, n: int) -> float:
        return min(self.decay, (1.0 + n) / (10.0 + n))

    @contextlib.contextmanager
    def applied(self) -> Iterator[None]:
        """The model holds the shadow weights inside the block, its own ones again after it."""
        if self.shadow is None:
            yield
            return
        with torch.no_grad():
            own = [p.detach().clone() for p in self.params]
            torch._foreach_copy_(self.params, self.shadow)
        try:
            yield
        finally:
            with torch.no_grad():
                torch._foreach_copy_(self.params, own)

    def state_dict(self) -> dict[str, torch.Tensor]:
        """{model state_dict key: shadow tensor}; empty before the first update."""
        return {} if self.shadow is None else dict(zip(self.names, self.shadow))

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        if not state:
            self.shadow = None
            return
        missing = [n for n in self.names if n not in state]
        if missing:
            raise KeyError(f"EMA state lacks {missing[:3]}{'...' if len(missing) > 3 else ''}")
        self.shadow = [state[n].detach().to(p.device, p.dtype).clone() for n, p in zip(self.names, self.params)]
