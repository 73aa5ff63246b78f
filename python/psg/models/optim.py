"""The fastest Adam update this torch offers on a device.

``fused`` runs the whole update of every parameter as one kernel (on the CPU since torch 2.4, on CUDA
since 2.0); ``foreach`` groups the tensors into a few multi-tensor operations; torch's default on
the CPU is a Python loop over the parameters, a dozen small operations each. All three compute
Adam's formula; they differ in rounding only. At psg's model sizes on a CPU the update is a visible
share of a training step (about 10 % of an inference-model step; ``python -m psg.bench inference``).
"""

from __future__ import annotations

import torch
from torch.torch_version import TorchVersion


def fast_adam_options(device: torch.device | str) -> dict[str, bool]:
    """Keyword arguments for ``torch.optim.Adam``/``AdamW`` that select the fused update where this
    torch has it on ``device``, else the multi-tensor one."""
    kind = torch.device(device).type
    fused_since = {"cpu": (2, 4), "cuda": (2, 0)}.get(kind)
    if fused_since and TorchVersion(torch.__version__) >= fused_since:
        return {"fused": True}
    return {"foreach": True}
