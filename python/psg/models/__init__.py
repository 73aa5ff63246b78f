"""Generative models for multivariate time series: TimeGAN, TTGAN and its conditional option CTTGAN.

``build_model(name, **config)`` is the one way the trainer, the sampler and the benchmarks make a model.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any

from psg.models.timegan import TimeGAN, TimeGANConfig
from psg.models.ttgan import TTGAN, TTGANConfig

# name -> (model class, config class, conditional?)
MODELS: dict[str, tuple[type[TimeGAN], type[TimeGANConfig], bool]] = {
    "timegan": (TimeGAN, TimeGANConfig, False),
    "ttgan": (TTGAN, TTGANConfig, False),
    "cttgan": (TTGAN, TTGANConfig, True),
}


def model_config(name: str, **overrides: Any) -> TimeGANConfig:
    """The config of model ``name`` with the overrides that it knows (unknown keys are ignored)."""
    if name not in MODELS:
        raise ValueError(f"unknown model {name!r}; expected one of {sorted(MODELS)}")
    _, cfg_cls, conditional = MODELS[name]
    known = {f.name for f in fields(cfg_cls)}
    cfg = cfg_cls(**{k: v for k, v in overrides.items() if k in known})
    if conditional and cfg.n_labels < 2:
        raise ValueError(f"{name} is conditional and needs at least 2 label classes, got n_labels={cfg.n_labels}")
    if not conditional and cfg.n_labels:
        raise ValueError(f"{name} is unconditional; use cttgan for labelled training")
    return cfg


def build_model(name: str, **overrides: Any) -> TimeGAN:
    cfg = model_config(name, **overrides)  # validates the name
    return MODELS[name][0](cfg)


__all__ = ["MODELS", "TTGAN", "TTGANConfig", "TimeGAN", "TimeGANConfig", "build_model", "model_config"]
