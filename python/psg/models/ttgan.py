"""TTGAN and CTTGAN (Sapai et al., Soft Robotics 2023), following the authors' code (shageenderan/TTGAN).

TTGAN is TimeGAN with the embedder and recovery replaced by Transformer encoders:

    e: X (B,T,F) -> Linear(F, D) + PE -> n_blocks post-LN blocks -> Linear(D, H) -> sigmoid -> H (B,T,H)
    r: H (B,T,H) -> Linear(H, D) + PE -> n_blocks post-LN blocks -> Linear(D, F) -> sigmoid -> X~ (B,T,F)

Generator, supervisor and discriminator stay recurrent (24 wide, 3/2/3 layers, GRU by default). The
losses, phases and optimiser layout are TimeGAN's (:mod:`psg.models.timegan`).

CTTGAN is the conditional option: ``n_labels > 0`` joins a one-hot behaviour/scenario label, repeated
along time, to the generator's noise and to the discriminator's input (H, H^ and E^ alike). Embedder,
recovery and supervisor are not conditioned, as in the authors' code.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch.nn as nn

from psg.models.nets import TransformerNet
from psg.models.timegan import TimeGAN, TimeGANConfig


@dataclass
class TTGANConfig(TimeGANConfig):
    seq_len: int = 50  # T: the authors' windows are 50 steps (5 s at 10 Hz)
    d_model: int = 256  # D: Transformer width of embedder and recovery
    n_blocks: int = 3  # encoder blocks in each of embedder and recovery
    n_heads: int = 8  # attention heads per block (d_model must be divisible by it)
    d_ff: int = 512  # feed-forward width inside each block
    causal: bool = False  # attend to steps <= t only (H_t from X_<=t, as in the RNNs); the authors' attend to all


class TTGAN(TimeGAN):
    cfg: TTGANConfig

    def build_autoencoder(self, cfg: TimeGANConfig) -> tuple[nn.Module, nn.Module]:
        assert isinstance(cfg, TTGANConfig)
        args = dict(
            seq_len=cfg.seq_len,
            d_model=cfg.d_model,
            n_blocks=cfg.n_blocks,
            n_heads=cfg.n_heads,
            d_ff=cfg.d_ff,
            causal=cfg.causal,
        )
        return (
            TransformerNet(cfg.n_features, cfg.hidden, **args),  # (B,T,F) -> (B,T,H)
            TransformerNet(cfg.hidden, cfg.n_features, **args),
        )  # (B,T,H) -> (B,T,F)
