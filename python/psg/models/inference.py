"""Inference model: the input sequence (dataset group ``inputs``) -> the target sequence
(group ``targets``, one output block per sub-group, e.g. force and markers).

Sapai et al. use a 3-layer LSTM; the authors' published checkpoints are 4 stacked
GRU-128 layers -> Dense, one network per output (preset ``authors_checkpoint``).
Sizes come from the dataset's groups (:meth:`InferenceConfig.from_groups`), never
from literal counts. Shapes: B batch, T steps, I inputs, O_g outputs of sub-group g.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any, Mapping

import torch
import torch.nn as nn

from psg.models.fused_rnn import FusedRecurrent, per_step
from psg.models.nets import CELLS


@dataclass
class InferenceConfig:
    n_inputs: int  # I: input features per step (the dataset's "inputs" group)
    targets: dict[str, int]  # target sub-group -> its feature count, in column order of the targets
    cell: str = "lstm"  # recurrent cell: "lstm" (the paper) or "gru" (the authors' checkpoints)
    hidden: int = 128  # units per recurrent layer
    num_layers: int = 3  # stacked recurrent layers (3 in the paper)
    dropout: float = 0.0  # dropout between recurrent layers (torch semantics; 0 = none)
    separate_models: bool = False  # True: one whole network per sub-group; False: shared body, one head each

    def __post_init__(self) -> None:
        if self.cell not in CELLS:
            raise ValueError(f"cell must be one of {CELLS}, got {self.cell!r}")
        if self.n_inputs < 1 or not self.targets or min(self.targets.values()) < 1:
            raise ValueError(f"need >= 1 input and >= 1 feature per target group, got {self.n_inputs}, {self.targets}")
        if self.hidden < 1 or self.num_layers < 1:
            raise ValueError("hidden and num_layers must be positive")

    @property
    def n_outputs(self) -> int:
        return sum(self.targets.values())

    @classmethod
    def from_groups(cls, groups: Mapping[str, Any], preset: str | None = None, **overrides: Any) -> InferenceConfig:
        """Config for a dataset's declared ``groups`` ({"inputs": [...], "targets": {sub: [...]}})."""
        targets = {name: len(cols) for name, cols in groups["targets"].items()}
        if preset and preset not in PRESETS:
            raise ValueError(f"unknown preset {preset!r}; choose from {sorted(PRESETS)}")
        base = dict(PRESETS[preset]) if preset else {}
        base.update(overrides)
        return cls(n_inputs=len(groups["inputs"]), targets=targets, **base)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


PRESETS: dict[str, dict[str, Any]] = {
    # The paper: a 3-layer LSTM. Its width is not given in the sheets; 128 matches the checkpoints.
    "paper": dict(cell="lstm", hidden=128, num_layers=3, separate_models=False),
    # The authors' public checkpoints: 4 x GRU-128 -> Dense, one network per output group.
    "authors_checkpoint": dict(cell="gru", hidden=128, num_layers=4, separate_models=True),
    # CPU-sized model for the quick experiment preset and the tests.
    "quick": dict(cell="lstm", hidden=32, num_layers=3, separate_models=False),
}


class _Body(FusedRecurrent):
    """Stacked recurrent layers: (B, T, I) -> (B, T, hidden); fused on the CPU (psg.models.fused_rnn)."""

    def __init__(self, cfg: InferenceConfig):
        super().__init__()
        rnn_cls = nn.LSTM if cfg.cell == "lstm" else nn.GRU
        self.rnn = rnn_cls(
            cfg.n_inputs,
            cfg.hidden,
            num_layers=cfg.num_layers,
            batch_first=True,
            dropout=cfg.dropout if cfg.num_layers > 1 else 0.0,
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.run_rnn(x)  # (B, T, hidden)


class InferenceModel(nn.Module):
    """Maps inputs to all target sub-groups; ``forward`` returns them concatenated in
    ``cfg.targets`` order, :meth:`split` cuts that back into the sub-groups."""

    def __init__(self, cfg: InferenceConfig):
        super().__init__()
        self.cfg = cfg
        names = list(cfg.targets)
        if cfg.separate_models:
            self.bodies = nn.ModuleDict({g: _Body(cfg) for g in names})
        else:
            self.body = _Body(cfg)
        self.heads = nn.ModuleDict({g: nn.Linear(cfg.hidden, cfg.targets[g]) for g in names})

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.cfg.separate_models:
            outs = [per_step(self.heads[g], self.bodies[g](x)) for g in self.cfg.targets]  # each (B, T, O_g)
        else:
            h = self.body(x)  # (B, T, hidden)
            outs = [per_step(self.heads[g], h) for g in self.cfg.targets]
        return torch.cat(outs, dim=-1)  # (B, T, sum O_g)

    def split(self, y: torch.Tensor) -> dict[str, torch.Tensor]:
        """(…, sum O_g) -> {g: (…, O_g)}."""
        parts = torch.split(y, list(self.cfg.targets.values()), dim=-1)
        return dict(zip(self.cfg.targets, parts))


def with_overrides(cfg: InferenceConfig, **changes: Any) -> InferenceConfig:
    """A copy of ``cfg`` with fields changed (validated again)."""
    return replace(cfg, **changes)


__all__ = ["PRESETS", "InferenceConfig", "InferenceModel", "with_overrides"]
