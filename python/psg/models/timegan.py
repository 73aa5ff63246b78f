"""TimeGAN (Yoon, Jarrett, van der Schaar, NeurIPS 2019), faithful to jsyoon0823/TimeGAN, in PyTorch.

Five per-step networks share one latent space of width H:

    H  = e(X)        embedder       X (B, T, F) -> H (B, T, H)
    X~ = r(H)        recovery       H -> X (reconstruction)
    E^ = g(Z, C)     generator      Z ~ U[0, 1) (B, T, F) -> latent
    H^ = s(E^)       supervisor     latent -> next-step latent
    Y  = d(H, C)     discriminator  latent -> one logit per step (B, T, 1)

Losses (constants from the authors' code, see docs/models.md), every BCE on logits:

    E0 = 10 sqrt(MSE(X, r(e(X))))                      embedding phase, and inside E
                                                      (windows with gaps: MSE and V over observed values)
    GS = MSE(H[:, 1:], s(H)[:, :-1])                   one-step-ahead supervision
    G  = BCE(1, d(H^)) + gamma BCE(1, d(E^)) + 100 sqrt(GS) + 100 V(r(H^), X)
         [+ 100 w V(dX^, dX) on the steps dX, with step_moments w > 0: not TimeGAN's, off by default]
         [+ 100 w sqrt(SW2(X^, X)), the sliced distance of whole windows, with sliced w > 0: not TimeGAN's, off]
    E  = E0 + 0.1 GS
    D  = BCE(1, d(H)) + BCE(0, d(H^)) + gamma BCE(0, d(E^))

C is an optional one-hot condition repeated along time (CTTGAN); it is joined to the generator's noise
and to the discriminator's input only.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F

from psg.models.nets import RecurrentNet

MODES = ("embedding", "supervised", "generator", "embedder", "discriminator")


@dataclass
class TimeGANConfig:
    n_features: int = 5  # F: features per time step; the noise Z has the same width, as in TimeGAN
    seq_len: int = 24  # T: window length in steps
    hidden: int = 24  # H: latent width, and the width of every recurrent layer
    num_layers: int = 3  # depth of embedder, recovery, generator, discriminator; supervisor has num_layers - 1
    cell: str = "gru"  # "gru" (default of both authors' codebases) or "lstm" (what the TTGAN paper text says)
    n_labels: int = 0  # K: condition classes; 0 = unconditional, > 0 = one-hot C joined to g's and d's inputs
    latent_activation: str = "sigmoid"  # output of g and s: "sigmoid" (TimeGAN, CTTGAN) or "linear" (ttgan.py)
    gamma: float = 1.0  # weight of the adversarial terms on E^ (the path that bypasses the supervisor)
    class_moments: bool = True  # conditional only: match V per label inside the batch (see docs/models.md)
    step_moments: float = 0.0  # weight of V on the steps X[t+1] - X[t] next to V on X (0: TimeGAN's loss)
    sliced: float = 0.0  # weight of the sliced distance between whole windows X^ and X (0: TimeGAN's loss)
    sliced_directions: int = 256  # fixed random unit directions in window space (T*F) that it projects on


def moment_loss(x_hat: torch.Tensor, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """V: mean |std difference| + mean |mean difference| over the batch axis, per step and feature.

    With ``mask`` (1 = observed, 0 = gap; same shape as x) the real moments use observed values only.
    """
    if mask is None:
        std_hat = torch.sqrt(x_hat.var(dim=0, unbiased=False) + 1e-6)  # (T, F)
        std = torch.sqrt(x.var(dim=0, unbiased=False) + 1e-6)  # (T, F)
        return (std_hat - std).abs().mean() + (x_hat.mean(dim=0) - x.mean(dim=0)).abs().mean()
    count = mask.sum(dim=0).clamp_min(1.0)  # (T, F) observed windows per step and feature
    mean = (mask * x).sum(dim=0) / count
    std = torch.sqrt((mask * (x - mean) ** 2).sum(dim=0) / count + 1e-6)
    std_hat = torch.sqrt(x_hat.var(dim=0, unbiased=False) + 1e-6)
    seen = (mask.sum(dim=0) > 0).to(x.dtype)  # a (step, feature) with no observation in the batch adds nothing
    n = seen.sum().clamp_min(1.0)
    return ((std_hat - std).abs() * seen).sum() / n + ((x_hat.mean(dim=0) - mean).abs() * seen).sum() / n


def sliced_distance(
    x_hat: torch.Tensor, x: torch.Tensor, directions: torch.Tensor, mask: torch.Tensor | None = None
) -> torch.Tensor:
    """SW2: mean squared difference of the sorted projections of whole windows on each direction.

    x_hat, x (B, T, F); directions (K, T*F), unit rows. It compares the two batches' distributions along
    each direction, so it sees what moves the features and the steps together, where V sees one value at a
    time. With ``mask`` only complete real windows count (a projection of a window with a gap is not
    observed); their quantiles are compared with the generated ones at as many levels as there are.
    """
    if mask is not None:
        x = x[mask.flatten(1).all(dim=1)]
    if len(x) < 2:
        return (x_hat * 0).sum()  # no complete window in the batch: no term, but a graph
    p_hat = x_hat.flatten(1) @ directions.T  # (B, K)
    p = x.flatten(1) @ directions.T  # (B', K)
    if len(p) == len(p_hat):
        q_hat, q = p_hat.sort(dim=0).values, p.sort(dim=0).values
    else:
        n = len(p)
        levels = (torch.arange(n, dtype=p.dtype, device=p.device) + 0.5) / n
        q_hat, q = torch.quantile(p_hat, levels, dim=0), p.sort(dim=0).values  # (n, K) each
    return ((q_hat - q) ** 2).mean()


def reconstruction_loss(x_tilde: torch.Tensor, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """E0 = 10 sqrt(MSE(X, X~)); with ``mask``, the MSE over observed values only (gaps give no gradient)."""
    if mask is None:
        return 10 * torch.sqrt(F.mse_loss(x_tilde, x))
    return 10 * torch.sqrt((mask * (x_tilde - x) ** 2).sum() / mask.sum().clamp_min(1.0))


def bce(logits: torch.Tensor, target: float) -> torch.Tensor:
    """Binary cross-entropy of per-step logits against a constant label, mean over batch x time."""
    return F.binary_cross_entropy_with_logits(logits, torch.full_like(logits, target))


class TimeGAN(nn.Module):
    def __init__(self, cfg: TimeGANConfig):
        super().__init__()
        if cfg.num_layers < 2:
            raise ValueError("num_layers must be >= 2 (the supervisor has num_layers - 1 layers)")
        if cfg.latent_activation not in ("sigmoid", "linear"):
            raise ValueError(f"latent_activation must be 'sigmoid' or 'linear', got {cfg.latent_activation!r}")
        if cfg.sliced < 0 or (cfg.sliced > 0 and cfg.sliced_directions < 1):
            raise ValueError(
                f"sliced must be >= 0 with at least one direction, got {cfg.sliced}, {cfg.sliced_directions}"
            )
        self.cfg = cfg
        Fd, H, K, L = cfg.n_features, cfg.hidden, cfg.n_labels, cfg.num_layers
        squash = cfg.latent_activation == "sigmoid"
        self.embedder, self.recovery = self.build_autoencoder(cfg)
        self.generator = RecurrentNet(Fd + K, H, H, L, cfg.cell, sigmoid=squash)  # (B,T,F+K) -> (B,T,H)
        self.supervisor = RecurrentNet(H, H, H, L - 1, cfg.cell, sigmoid=squash)  # (B,T,H) -> (B,T,H)
        self.discriminator = RecurrentNet(H + K, H, 1, L, cfg.cell, sigmoid=False)  # (B,T,H+K) -> (B,T,1)
        if cfg.sliced > 0:  # fixed, from a constant seed: the same in every run and after a resume, not saved
            g = torch.Generator().manual_seed(0)
            dirs = torch.randn(cfg.sliced_directions, cfg.seq_len * Fd, generator=g)
            self.register_buffer("slice_directions", dirs / dirs.norm(dim=1, keepdim=True), persistent=False)

    def build_autoencoder(self, cfg: TimeGANConfig) -> tuple[nn.Module, nn.Module]:
        """Embedder (B,T,F) -> (B,T,H) and recovery (B,T,H) -> (B,T,F); TTGAN overrides this."""
        H, L = cfg.hidden, cfg.num_layers
        return (
            RecurrentNet(cfg.n_features, H, H, L, cfg.cell, sigmoid=True),
            RecurrentNet(H, H, cfg.n_features, L, cfg.cell, sigmoid=True),
        )

    def param_groups(self) -> dict[str, list[nn.Parameter]]:
        """Which parameters each of the five TimeGAN optimisers moves."""
        return {
            "embedding": [*self.embedder.parameters(), *self.recovery.parameters()],  # E0 -> {e, r}
            "supervised": [*self.supervisor.parameters()],  # GS -> {g, s}; only s receives a gradient
            "generator": [*self.generator.parameters(), *self.supervisor.parameters()],  # G -> {g, s}
            "embedder": [*self.embedder.parameters(), *self.recovery.parameters()],  # E -> {e, r}
            "discriminator": [*self.discriminator.parameters()],  # D -> {d}
        }

    # --- pieces -------------------------------------------------------------------------------
    def _with_condition(self, x: torch.Tensor, c: torch.Tensor | None) -> torch.Tensor:
        """Join a one-hot label, repeated along time, to x: (B,T,I) + (B,) -> (B,T,I+K)."""
        if self.cfg.n_labels == 0:
            return x
        if c is None:
            raise ValueError("this model is conditional: pass a label per window")
        onehot = F.one_hot(c.long(), self.cfg.n_labels).to(x.dtype)  # (B, K)
        return torch.cat([x, onehot[:, None, :].expand(-1, x.shape[1], -1)], dim=2)

    def generate_latent(self, z: torch.Tensor, c: torch.Tensor | None = None) -> torch.Tensor:
        return self.generator(self._with_condition(z, c))  # (B,T,F) -> E^ (B,T,H)

    def discriminate(self, h: torch.Tensor, c: torch.Tensor | None = None) -> torch.Tensor:
        return self.discriminator(self._with_condition(h, c))  # (B,T,H) -> logits (B,T,1)

    def supervised_mse(self, h: torch.Tensor) -> torch.Tensor:
        """GS: s must predict the *next* latent, so s(H) at step t is compared with H at t + 1."""
        return F.mse_loss(self.supervisor(h)[:, :-1], h[:, 1:])

    def moments(
        self, x_hat: torch.Tensor, x: torch.Tensor, c: torch.Tensor | None, m: torch.Tensor | None = None
    ) -> torch.Tensor:
        """V over the batch; with labels and class_moments, the label-frequency-weighted V of each label."""
        if c is None or not self.cfg.class_moments:
            return moment_loss(x_hat, x, m)
        parts = [
            (c == k).float().mean() * moment_loss(x_hat[c == k], x[c == k], None if m is None else m[c == k])
            for k in torch.unique(c)
        ]
        return torch.stack(parts).sum()

    def generator_loss(
        self,
        y_fake: torch.Tensor,
        y_fake_e: torch.Tensor,
        gs: torch.Tensor,
        x_hat: torch.Tensor,
        x: torch.Tensor,
        c: torch.Tensor | None,
        m: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """G = BCE(1, d(H^)) + gamma BCE(1, d(E^)) + 100 sqrt(GS) + 100 V(X^, X), from its pieces;
        with ``step_moments`` w > 0, + 100 w V(dX^, dX) on the steps dX = X[:, 1:] - X[:, :-1];
        with ``sliced`` w > 0, + 100 w sqrt(SW2(X^, X)) (:func:`sliced_distance`)."""
        g_u, g_u_e = bce(y_fake, 1.0), bce(y_fake_e, 1.0)
        v = self.moments(x_hat, x, c, m)
        loss = g_u + self.cfg.gamma * g_u_e + 100 * torch.sqrt(gs) + 100 * v
        parts = {"g_u": g_u, "g_u_e": g_u_e, "gs": gs, "v": v}
        if self.cfg.step_moments > 0:  # a step is observed only where both of its ends are
            m_step = None if m is None else m[:, 1:] * m[:, :-1]
            parts["v_step"] = self.moments(x_hat.diff(dim=1), x.diff(dim=1), c, m_step)
            loss = loss + 100 * self.cfg.step_moments * parts["v_step"]
        if self.cfg.sliced > 0:
            parts["sw"] = sliced_distance(x_hat, x, self.slice_directions, m)
            loss = loss + 100 * self.cfg.sliced * torch.sqrt(parts["sw"] + 1e-12)
        return loss, {"g": loss, **parts}

    def discriminator_loss(self, y_real: torch.Tensor, y_fake: torch.Tensor, y_fake_e: torch.Tensor) -> torch.Tensor:
        """D = BCE(1, d(H)) + BCE(0, d(H^)) + gamma BCE(0, d(E^))."""
        return bce(y_real, 1.0) + bce(y_fake, 0.0) + self.cfg.gamma * bce(y_fake_e, 0.0)

    # --- the five losses ----------------------------------------------------------------------
    def forward(
        self,
        mode: str,
        x: torch.Tensor,
        z: torch.Tensor | None = None,
        c: torch.Tensor | None = None,
        m: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Loss of one optimiser step (``mode`` in MODES) on real windows x (B,T,F) and noise z (B,T,F).

        ``m`` is the optional observation mask of x (1 observed, 0 gap; gaps in x already filled). The parts
        are detached tensors, so that nothing waits for the device until someone reads them.
        One entry point so that DistributedDataParallel sees every step as one forward call; this is the
        reference formulation (``psg.gan.train.Trainer`` has a faster, equivalent joint iteration).
        """
        if m is not None:  # whatever a gap holds (NaN included) never reaches a net or a loss
            x = torch.where(m > 0, x, torch.zeros_like(x))
        if mode == "embedding":
            e0 = reconstruction_loss(self.recovery(self.embedder(x)), x, m)
            return e0, {"e0": e0.detach()}
        if mode == "supervised":
            gs = self.supervised_mse(self.embedder(x))
            return gs, {"gs": gs.detach()}
        if mode == "embedder":
            h = self.embedder(x)  # (B, T, H)
            e0 = reconstruction_loss(self.recovery(h), x, m)
            gs = self.supervised_mse(h)
            e = e0 + 0.1 * gs
            return e, {"e": e.detach(), "e0": e0.detach()}
        assert z is not None, "generator and discriminator steps need noise"
        if mode == "generator":
            e_hat = self.generate_latent(z, c)  # (B, T, H)
            h_hat = self.supervisor(e_hat)  # (B, T, H)
            gs = self.supervised_mse(self.embedder(x))
            loss, parts = self.generator_loss(
                self.discriminate(h_hat, c), self.discriminate(e_hat, c), gs, self.recovery(h_hat), x, c, m
            )
            return loss, {k: v.detach() for k, v in parts.items()}
        if mode == "discriminator":
            with torch.no_grad():  # only d moves in this step
                h = self.embedder(x)
                e_hat = self.generate_latent(z, c)
                h_hat = self.supervisor(e_hat)
            d = self.discriminator_loss(
                self.discriminate(h, c), self.discriminate(h_hat, c), self.discriminate(e_hat, c)
            )
            return d, {"d": d.detach()}
        raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")

    @torch.no_grad()
    def sample(
        self, n: int, c: torch.Tensor | None = None, generator: torch.Generator | None = None, batch_size: int = 1024
    ) -> torch.Tensor:
        """n windows in the model's [0, 1] scale: X^ = r(s(g(Z, C))) with Z ~ U[0, 1). Returns (n, T, F)."""
        device = next(self.parameters()).device
        out = []
        for start in range(0, n, batch_size):
            b = min(batch_size, n - start)
            z = torch.rand(b, self.cfg.seq_len, self.cfg.n_features, generator=generator).to(device)
            cb = None if c is None else c[start : start + b].to(device)
            out.append(self.recovery(self.supervisor(self.generate_latent(z, cb))))
        return torch.cat(out) if out else torch.empty(0, self.cfg.seq_len, self.cfg.n_features)
