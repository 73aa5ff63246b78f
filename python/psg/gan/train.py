"""Train TimeGAN, TTGAN or CTTGAN with the TimeGAN protocol (three phases, five Adam optimisers).

    python -m psg.train timegan|ttgan|cttgan --data DIR|sines|stocks|FILE.csv [--preset P]
        [--iterations N] [--budget-minutes M] [--device cpu|cuda] [--seed S] --out RUN_DIR
    python -m psg.train --resume RUN_DIR
    python -m psg.train ttgan --data stocks --preset cpu --budget-minutes 15 --best-of 2 --out RUN_DIR
                                                      # 2 seeds side by side, the better kept (psg.gan.best_of)
    torchrun --nproc_per_node 2 -m psg.train ...      # DistributedDataParallel (gloo on CPU, nccl on GPU)

A run directory holds ``config.json``, ``losses.csv`` and ``checkpoints/`` (``step_XXXXXXXX.pt`` every
``checkpoint_every`` steps and at the end, ``last.pt`` pointing at the newest). One *step* is one
iteration of a phase; a run has at most 3 x ``iterations`` steps: embedding, supervised, joint.

Stopping at quality (all optional, on in the ``cpu`` preset): a ``holdout`` fraction of the windows is
kept out of training; the embedding and supervised phases end when their loss on it plateaus
(``early_stop``); the joint phase scores the generator every ``quality_every`` steps against the held-out
windows (:func:`quality_score`) and keeps the best model in ``checkpoints/best.pt``;
``budget_minutes`` bounds the wall time (split across the phases, see :class:`Budget`). With ``ema_decay``
(on in the ``cpu`` preset) the quality score, best.pt and the samples use an average of the generator's
recent weights (:mod:`psg.gan.ema`); training itself is unchanged. With ``mix_late`` N the joint phase's
end also writes N ``late_*.pt`` checkpoints, which :func:`psg.gan.generate.load_run` samples alike with
best.pt.
"""

from __future__ import annotations

import contextlib
import gc
import json
import math
import os
import shutil
import signal
import sys
import threading
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import torch
import torch.distributed as dist
import torch.nn.functional as F

from psg import PsgError
from psg.dataset import MinMaxScaler
from psg.gan import checkpoint
from psg.gan.data import DataError, WindowSet, load_windows
from psg.gan.ema import WeightAverage
from psg.gan.log import LossLog, loss_text, progress_bars
from psg.models import MODELS, build_model
from psg.models.fused_attention import use_fused_attention
from psg.models.fused_rnn import frozen_weights, use_fused_rnn
from psg.models.optim import fast_adam_options
from psg.models.threads import torch_threads
from psg.models.timegan import reconstruction_loss

PHASES = ("embedding", "supervised", "joint")


@dataclass
class TrainConfig:
    model: str = "ttgan"  # "timegan", "ttgan" or "cttgan"
    data: str = "sines"  # --data: "sines", "stocks", FILE.csv, FILE.npy or a psg data-set directory
    out: str = "runs/gan"  # RUN_DIR: config, losses.csv and checkpoints go here
    preset: str = ""  # name of the preset the values came from (a record; the values below are what counts)
    seq_len: int = 24  # T: window length in steps
    batch_size: int = 128  # windows per mini-batch, per process under torchrun
    iterations: int = 50_000  # iterations of *each* of the three phases
    lr: float = 1e-3  # Adam learning rate of all five optimisers
    joint_lr: float = 0.0  # Adam learning rate in the joint phase (0 = lr; the autoencoder phases keep lr)
    joint_lr_decay: float = 0.0  # joint lr falls linearly to 0 over this last share of the phase (0 = constant)
    betas: tuple[float, float] = (0.9, 0.999)  # Adam betas
    eps: float = 1e-8  # Adam epsilon
    d_threshold: float = 0.15  # the discriminator is stepped only when its loss exceeds this
    ema_decay: float = 0.0  # joint phase: average g, s, r weights with this decay for scores and samples (0 = off)
    mix_late: int = 0  # joint phase: also keep this many checkpoints spread over its last (1 - late_from), as
    # checkpoints/late_XXXXXXXX.pt, and sample them alike with best.pt (0 = best.pt alone; psg.gan.generate)
    late_from: float = 0.7  # share of the joint phase (time or iterations) after which the mix_late checkpoints fall
    seed: int = 0  # seeds weights, data shuffling, batches and noise (process r uses seed + r for batches)
    device: str = "cpu"  # "cpu" or "cuda" (under torchrun each process takes cuda:LOCAL_RANK)
    checkpoint_every: int = 1000  # steps between checkpoints; 0 = only at the end
    keep_checkpoints: int = 3  # how many step_*.pt files to keep
    log_every: int = 10  # steps between rows of losses.csv (the last step of each phase is always logged)
    label_key: str | None = None  # CTTGAN: episode-meta key (or CSV column) giving each window's class
    threads: int = 0  # torch CPU threads; 0 = torch's default
    model_args: dict[str, Any] = field(default_factory=dict)  # model-config overrides (hidden, cell, d_model...)
    fast_step: bool = (
        True  # the fused joint iteration (same losses as the reference one, fewer passes); False = reference
    )
    fused_gru: bool = (
        True  # CPU: GRU or LSTM layers as one native call each (psg.models.fused_rnn; same function); False = torch's
    )
    fused_attention: bool = (
        True  # CPU: TTGAN's attention as one native call (psg.models.fused_attention); False = torch's
    )
    budget_minutes: float = 0.0  # wall-time budget of the whole run (0 = none: run the iterations)
    budget_split: tuple[float, float] = (0.15, 0.10)  # budget shares of the embedding and supervised phases (max)
    holdout: float = 0.0  # fraction of windows kept out of training for validation and quality (0 = TimeGAN: none)
    early_stop: bool = False  # end embedding/supervised when the held-out loss stops improving
    val_every: int = 50  # steps between held-out losses in the embedding and supervised phases
    patience: int = 6  # held-out checks without a 1 % improvement before a phase ends
    quality_every: int = 0  # joint steps between quality scores (0 = never; best.pt needs it)
    quality_from: float = 0.1  # share of the joint phase (its time with a budget, else its iterations) whose
    # scores are logged but cannot make best.pt: the first generators can match the score and not the data
    snapshot_minutes: list[float] = field(default_factory=list)  # copy best.pt to best_at_<M>min.pt at these minutes
    keep_gaps: bool = True  # data-set windows with NaN gaps are kept and trained with masked losses
    tf32: bool = False  # CUDA: allow TF32 matmuls (ignored on the CPU)
    amp: str = ""  # CUDA: "bf16" autocasts the forward passes (ignored on the CPU)


PRESETS: dict[str, dict[str, Any]] = {
    "timegan-paper": dict(seq_len=24, batch_size=128, iterations=50_000, lr=1e-3, betas=(0.9, 0.999), eps=1e-8),
    "ttgan-paper": dict(seq_len=50, batch_size=256, iterations=10_000, lr=5e-4, betas=(0.9, 0.98), eps=1e-9),
    # Chosen for quality per minute on 2 CPU cores (a 3-minute sweep of batch, lr, depth and width:
    # docs/models.md, which also lists its deviations from TimeGAN).
    "cpu": dict(
        seq_len=24,
        batch_size=64,
        iterations=40_000,  # a cap only: at 15 minutes on a fast 2-core machine the budget, not the count, ends the run
        lr=2e-3,
        betas=(0.9, 0.999),
        eps=1e-8,
        holdout=0.1,
        early_stop=True,
        val_every=50,
        patience=6,
        quality_every=100,
        ema_decay=0.999,
        joint_lr_decay=0.3,  # still improving at 15 minutes: the last 30 % of the joint time anneals
        checkpoint_every=0,
        log_every=50,
        # TTGAN's Transformers at d_model 32, 1 block, FFN 64: twice the joint steps of d_model 64 x 2 blocks
        # in 15 minutes, and lower disc on 6 of 6 seeds (docs/models.md, "TTGAN's width").
        model_args=dict(hidden=24, num_layers=3, d_model=32, n_blocks=1, n_heads=4, d_ff=64),
    ),
    "tiny": dict(
        seq_len=8,
        batch_size=16,
        iterations=20,
        lr=1e-3,
        checkpoint_every=10,
        log_every=1,
        threads=1,
        model_args=dict(hidden=8, d_model=16, n_blocks=1, n_heads=2, d_ff=32),
    ),
}
DEFAULT_PRESET = {"timegan": "timegan-paper", "ttgan": "ttgan-paper", "cttgan": "ttgan-paper"}
# What a preset adds to the model_args of one model only, where it was measured for that model alone.
PRESET_MODEL_ARGS: dict[tuple[str, str], dict[str, Any]] = {
    # The sliced distance of whole windows (docs/models.md, "Measured: the sliced distance"), Stocks at 15 minutes:
    # TTGAN disc 0.142 -> 0.062 over 5 seeds, lower on 5 of 5, and 0.049 [0.022, 0.076] over 11; TimeGAN 0.081 ->
    # 0.016 in 3 pairs side by side, lower on 3 of 3. Not measured for CTTGAN: off there.
    ("cpu", "ttgan"): dict(sliced=1.0),
    ("cpu", "timegan"): dict(sliced=1.0),
}


def make_config(model: str, preset: str | None = None, **overrides: Any) -> TrainConfig:
    """Preset values, then explicit overrides (None means "not given")."""
    preset = preset or DEFAULT_PRESET.get(model, "timegan-paper")
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; expected one of {sorted(PRESETS)}")
    values = {**PRESETS[preset], **{k: v for k, v in overrides.items() if v is not None}}
    values["model_args"] = {
        **PRESETS[preset].get("model_args", {}),
        **PRESET_MODEL_ARGS.get((preset, model), {}),
        **(overrides.get("model_args") or {}),
    }
    if values.get("budget_minutes") and not values.get("holdout"):  # a budget keeps the best model: it needs a score
        values.setdefault("quality_every", 0)
        values["holdout"] = 0.1
        values["quality_every"] = values["quality_every"] or 100
    return TrainConfig(model=model, preset=preset, **values)


def quality_score(real: np.ndarray, synthetic: np.ndarray) -> float:
    """Cheap quality of synthetic windows against held-out real ones, both (n, T, F) in [0, 1]; 0 is best.

    The sum of three deterministic statistics of :mod:`psg.metrics.stats`: marginal (histogram total
    variation), autocorrelation and cross-feature correlation differences. No training, so it costs
    milliseconds where the discriminative score costs a minute; docs/models.md shows how it ranks
    checkpoints against the discriminative score.
    """
    from psg.metrics.stats import autocorrelation_score, correlation_score, marginal_score

    return marginal_score(real, synthetic) + autocorrelation_score(real, synthetic) + correlation_score(real, synthetic)


def late_due(cfg: TrainConfig, saved: list[int], progress: float, last_step: bool) -> bool:
    """Whether this joint step writes the next ``mix_late`` checkpoint: the i-th of N falls at the share
    ``late_from + (1 - late_from) * i / N`` of the joint phase, the N-th at its last step."""
    n = len(saved)
    if n >= cfg.mix_late:
        return False
    return last_step or progress >= cfg.late_from + (1.0 - cfg.late_from) * (n + 1) / cfg.mix_late


class Budget:
    """Wall-time deadlines of the phases (seconds of run time, counted across resumes).

    Embedding may use up to ``split[0]`` of the budget, supervised up to ``split[1]`` more from where
    embedding ended (so an early stop hands its time on), and the joint phase the rest.
    """

    def __init__(self, minutes: float, split: tuple[float, float]):
        self.total = 60.0 * minutes
        self.split = split

    def deadline(self, phase: int, phase_start_s: float) -> float:
        if self.total <= 0:
            return math.inf
        if phase == 0:
            return self.split[0] * self.total
        if phase == 1:
            return min(phase_start_s + self.split[1] * self.total, self.total)
        return self.total


def _cpu_copy(obj: Any) -> Any:
    """A deep copy with every tensor detached onto the CPU, so a background write sees a frozen state."""
    if isinstance(obj, torch.Tensor):
        return obj.detach().to("cpu", copy=True)
    if isinstance(obj, dict):
        return {k: _cpu_copy(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(_cpu_copy(v) for v in obj)
    return obj


class CheckpointWriter:
    """Writes checkpoints on one background thread so the loop does not wait for the disk."""

    def __init__(self) -> None:
        self.thread: threading.Thread | None = None
        self.error: BaseException | None = None

    def submit(self, work: Any) -> None:
        self.wait()

        def body() -> None:
            try:
                work()
            except BaseException as exc:  # re-raised in the training thread by wait()
                self.error = exc

        self.thread = threading.Thread(target=body, name="psg-checkpoint", daemon=True)
        self.thread.start()

    def wait(self) -> None:
        if self.thread is not None:
            self.thread.join()
            self.thread = None
        if self.error is not None:
            err, self.error = self.error, None
            raise err


class Trainer:
    """The model, its five optimisers and the step schedule; ``step()`` advances one phase iteration."""

    def __init__(self, cfg: TrainConfig, data: WindowSet, scaler: MinMaxScaler | None = None):
        if cfg.model not in MODELS:
            raise ValueError(f"unknown model {cfg.model!r}; expected one of {sorted(MODELS)}")
        if data.windows.shape[1] != cfg.seq_len:
            raise DataError(f"data windows have {data.windows.shape[1]} steps, config seq_len is {cfg.seq_len}")
        if cfg.mix_late < 0 or not 0.0 <= cfg.late_from < 1.0:
            raise ValueError(f"mix_late must be >= 0 and late_from in [0, 1), got {cfg.mix_late} and {cfg.late_from}")
        conditional = MODELS[cfg.model][2]
        if conditional and data.labels is None:
            raise DataError(f"{cfg.model} needs labelled windows: give --label-key (episode meta key or CSV column)")
        self.cfg, self.data = cfg, data
        self.world = dist.get_world_size() if dist.is_initialized() else 1
        self.rank = dist.get_rank() if dist.is_initialized() else 0
        self.device = torch.device(cfg.device)
        n_val = int(round(cfg.holdout * len(data.windows))) if cfg.holdout > 0 else 0
        if n_val and len(data.windows) - n_val < 2:
            raise DataError(f"{len(data.windows)} windows are too few to hold out {cfg.holdout:.0%} for validation")
        n_train = len(data.windows) - n_val  # the loaders shuffle: the last n_val windows are held out
        self.scaler = scaler or MinMaxScaler().fit(data.windows[:n_train], data.feature_names)
        # (n, T, F) in [0, 1] with gaps filled by 0; the observed mask (None without gaps); labels (n,) or None
        self.x, self.m, self.c = self._tensors(data.windows[:n_train], data.labels[:n_train] if conditional else None)
        self.val = (
            self._tensors(data.windows[n_train:], data.labels[n_train:] if conditional else None) if n_val else None
        )
        torch.manual_seed(cfg.seed)  # identical initial weights in every process
        n_labels = len(data.label_names) if conditional else 0
        self.model = build_model(
            cfg.model, n_features=self.x.shape[2], seq_len=cfg.seq_len, n_labels=n_labels, **cfg.model_args
        ).to(self.device)
        use_fused_rnn(self.model, cfg.fused_gru)
        use_fused_attention(self.model, cfg.fused_attention)
        self.net: torch.nn.Module = self.model
        if self.world > 1:  # every step is one forward of the whole model; unused nets are skipped
            self.net = torch.nn.parallel.DistributedDataParallel(self.model, find_unused_parameters=True)
        # fast: a fused (or multi-tensor) Adam update instead of a Python loop over parameters (same formula)
        adam_options = fast_adam_options(self.device) if cfg.fast_step else {}
        self.opts = {
            name: torch.optim.Adam(params, lr=cfg.lr, betas=tuple(cfg.betas), eps=cfg.eps, **adam_options)
            for name, params in self.model.param_groups().items()
        }
        self.opt_params = {name: [p for g in o.param_groups for p in g["params"]] for name, o in self.opts.items()}
        self.ema = WeightAverage(self.model, cfg.ema_decay) if cfg.ema_decay else None  # psg.gan.ema
        self._lr: float | None = None  # the rate the optimisers hold now (None: not set yet, or as loaded)
        self.joint_clock = 0.0  # share of the joint phase's budget time used (run() sets it; 0 without a budget)
        self.batches = torch.Generator().manual_seed(cfg.seed + 7919 * self.rank)  # batches and noise
        self.pin = self.device.type == "cuda"  # noise is drawn on the host (same stream as the CPU) and copied async
        self.steps_done = 0
        it = cfg.iterations
        self.state: dict[str, Any] = {  # loop state that a checkpoint carries (plain values only)
            "phase_starts": [0, it, 2 * it],  # global step at which each phase starts (moved by early stops)
            "run_end": None,  # the step at which the joint phase ended early (None: after its iterations)
            "phase_start_s": [0.0, 0.0, 0.0],  # run time at which each phase started
            "elapsed_s": 0.0,  # run time spent so far, over all calls
            "stopped": ["", "", ""],  # why each phase ended: iterations, plateau or budget
            "val_best": math.inf,
            "val_bad": 0,  # plateau detection of the current phase
            "best_score": math.inf,
            "best_step": -1,  # the joint phase's best quality score and where
            "snapshots_done": [],  # snapshot_minutes already written
            "late_saved": [],  # steps of the mix_late checkpoints written so far
            "timings": {
                "setup": 0.0,
                "embedding": 0.0,
                "supervised": 0.0,
                "joint": 0.0,
                "validation": 0.0,
                "quality": 0.0,
                "checkpoints": 0.0,
            },  # seconds, where the time went
        }

    def _tensors(
        self, windows: np.ndarray, labels: np.ndarray | None
    ) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor | None]:
        """Scaled windows on the device with gaps filled, their observed mask (None without gaps), labels."""
        scaled = self.scaler.transform(windows).astype("float32")
        observed = np.isfinite(scaled)
        mask = None if observed.all() else torch.from_numpy(observed.astype("float32")).to(self.device)
        x = torch.from_numpy(np.where(observed, scaled, 0.0).astype("float32")).to(self.device)
        c = torch.from_numpy(labels).to(self.device) if labels is not None else None
        return x, mask, c

    @property
    def total_steps(self) -> int:
        """Steps of the whole run (the maximum; fewer when a phase stops early)."""
        end = self.state["run_end"]
        return self.state["phase_starts"][2] + self.cfg.iterations if end is None else end

    @property
    def finished(self) -> bool:
        return self.steps_done >= self.total_steps

    def where(self, step: int) -> tuple[str, int]:
        """(phase, iteration within the phase) of a 0-based global step."""
        starts = self.state["phase_starts"]
        p = 2 if step >= starts[2] else 1 if step >= starts[1] else 0
        return PHASES[p], step - starts[p]

    def enter_phase(self, phase: int) -> None:
        """Jump to the start of a phase (benchmarks and tests)."""
        self.steps_done = self.state["phase_starts"][phase]

    def end_phase(self, reason: str, now_s: float) -> None:
        """End the current phase at the current step; the next one starts here."""
        p = PHASES.index(self.where(self.steps_done - 1)[0])
        self.state["stopped"][p] = reason
        if p < 2:
            starts = self.state["phase_starts"]
            starts[p + 1] = self.steps_done
            if p == 0:
                starts[2] = self.steps_done + self.cfg.iterations
            self.state["phase_start_s"][p + 1] = now_s
            self.state["val_best"], self.state["val_bad"] = math.inf, 0
        else:
            self.state["run_end"] = self.steps_done

    def batch(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None, torch.Tensor | None]:
        """A fresh random mini-batch: windows (B, T, F), noise Z ~ U[0, 1) (B, T, F), labels (B,), mask or None."""
        idx = torch.randperm(len(self.x), generator=self.batches)[: self.cfg.batch_size]
        z = torch.rand(len(idx), *self.x.shape[1:], generator=self.batches)
        if self.pin:
            z, idx = (
                z.pin_memory().to(self.device, non_blocking=True),
                idx.pin_memory().to(self.device, non_blocking=True),
            )
        return (self.x[idx], z, None if self.c is None else self.c[idx], None if self.m is None else self.m[idx])

    def autocast(self) -> Any:
        if self.cfg.amp == "bf16" and self.device.type == "cuda":
            return torch.autocast("cuda", dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def _descend(self, name: str, loss: torch.Tensor) -> None:
        opt = self.opts[name]
        opt.zero_grad(set_to_none=True)
        if self.world > 1:
            loss.backward()  # DDP all-reduces every gradient that this step produced
        else:
            loss.backward(inputs=self.opt_params[name])  # only what this step moves
        opt.step()

    def update(
        self, name: str, x: torch.Tensor, z: torch.Tensor | None, c: torch.Tensor | None, m: torch.Tensor | None = None
    ) -> dict[str, torch.Tensor]:
        with self.autocast():
            loss, parts = self.net(name, x, z, c, m)
        self._descend(name, loss)
        return parts

    def joint_iteration(self) -> dict[str, Any]:
        """The reference joint iteration: each update is its own forward pass of the model."""
        parts: dict[str, Any] = {}
        for _ in range(2):  # two generator/embedder updates per discriminator check
            x, z, c, m = self.batch()
            parts.update(self.update("generator", x, z, c, m))
            parts.update(self.update("embedder", x, z, c, m))
        x, z, c, m = self.batch()
        with torch.no_grad(), self.autocast():
            d_loss, _ = self.model("discriminator", x, z, c, m)
        if self.world > 1:  # every process must take the same branch
            dist.all_reduce(d_loss)
            d_loss /= self.world
        stepped = d_loss.item() > self.cfg.d_threshold  # the protocol's one host read per iteration
        if stepped:
            self.update("discriminator", x, z, c, m)
        return {**parts, "d": d_loss.detach(), "d_stepped": float(stepped)}

    def joint_iteration_fast(self) -> dict[str, Any]:
        """The same mathematics as :meth:`joint_iteration`, with fewer and larger passes.

        * The generator step moves only g and s, so e(X) and r(e(X)) are the same before and after it:
          one embedder/recovery pass serves the generator's GS target and the embedder step.
        * Calls of one net on different inputs are batched: s on [E^; H] and d on [H^; E^] (and on
          [H; H^; E^] in the discriminator check); each loss still averages its own part.
        * The discriminator check keeps its graph, so a discriminator step needs no second forward.
        * A net that a step only passes a gradient through runs with :func:`frozen_weights`, so the
          fused layers skip weight gradients that the step would discard.
        """
        mdl, parts = self.model, {}
        for _ in range(2):
            x, z, c, m = self.batch()
            B = len(x)
            with self.autocast():
                h = mdl.embedder(x)  # (B, T, H); kept for the embedder step
                x_tilde = mdl.recovery(h)
                target = h.detach()  # GS moves s only: its target is a constant here
                e_hat = mdl.generate_latent(z, c)
                s_out = mdl.supervisor(torch.cat([e_hat, target]))  # [s(E^); s(H)]
                h_hat = s_out[:B]
                gs = F.mse_loss(s_out[B:, :-1], target[:, 1:])
                with frozen_weights(mdl.discriminator, mdl.recovery):  # G moves g and s only
                    y = mdl.discriminate(torch.cat([h_hat, e_hat]), None if c is None else torch.cat([c, c]))
                    x_hat = mdl.recovery(h_hat)
                g_loss, g_parts = mdl.generator_loss(y[:B], y[B:], gs, x_hat, x, c, m)
            self._descend("generator", g_loss)
            with self.autocast():
                e0 = reconstruction_loss(x_tilde, x, m)
                with frozen_weights(mdl.supervisor):  # E moves e and r only
                    gs_new = mdl.supervised_mse(h)  # s has just moved: GS with the new supervisor
                e = e0 + 0.1 * gs_new
            self._descend("embedder", e)
            parts.update({k: v.detach() for k, v in g_parts.items()})
            parts.update({"e": e.detach(), "e0": e0.detach()})
        x, z, c, m = self.batch()
        B = len(x)
        with self.autocast():
            with torch.no_grad():
                h = mdl.embedder(x)
                e_hat = mdl.generate_latent(z, c)
                h_hat = mdl.supervisor(e_hat)
            y = mdl.discriminate(torch.cat([h, h_hat, e_hat]), None if c is None else torch.cat([c, c, c]))
            d_loss = mdl.discriminator_loss(y[:B], y[B : 2 * B], y[2 * B :])
        stepped = d_loss.item() > self.cfg.d_threshold
        if stepped:
            self._descend("discriminator", d_loss)
        return {**parts, "d": d_loss.detach(), "d_stepped": float(stepped)}

    def step(self) -> tuple[str, int, dict[str, Any]]:
        phase, it = self.where(self.steps_done)
        self._set_lr(self.phase_lr(phase, it))
        if phase == "embedding":
            parts = self.update("embedding", *self.batch())
        elif phase == "supervised" and self.cfg.fast_step and self.world == 1:
            x, _, _, m = self.batch()
            with self.autocast():
                with torch.no_grad():  # GS moves s only: no graph through the embedder
                    h = self.model.embedder(x)
                gs = self.model.supervised_mse(h)
            self._descend("supervised", gs)
            parts = {"gs": gs.detach()}
        elif phase == "supervised":
            parts = self.update("supervised", *self.batch())
        elif self.cfg.fast_step and self.world == 1:
            parts = self.joint_iteration_fast()
        else:
            parts = self.joint_iteration()
        if phase == "joint" and self.ema is not None:
            self.ema.update(it)
        self.steps_done += 1
        return phase, it, parts

    def phase_lr(self, phase: str, it: int) -> float:
        """The learning rate of iteration ``it`` of ``phase``: the joint phase's falls linearly to 0 over
        its last ``joint_lr_decay`` share, of budget time or of iterations, whichever ends the phase first."""
        cfg = self.cfg
        if phase != "joint":
            return cfg.lr
        lr = cfg.joint_lr if cfg.joint_lr > 0 else cfg.lr
        if cfg.joint_lr_decay <= 0:
            return lr
        return lr * min(1.0, max(0.0, 1.0 - self.joint_progress(it)) / cfg.joint_lr_decay)

    def joint_progress(self, it: int) -> float:
        """Share of the joint phase done after ``it`` iterations: of budget time or of iterations, whichever is further."""
        return max(self.joint_clock, it / self.cfg.iterations)

    def _set_lr(self, lr: float) -> None:
        """Give every optimiser this learning rate (a phase's); a no-op when they hold it already."""
        if lr != self._lr:
            for opt in self.opts.values():
                for group in opt.param_groups:
                    group["lr"] = lr
            self._lr = lr

    # --- validation and quality ---------------------------------------------------------------
    @torch.no_grad()
    def validation_loss(self, phase: str) -> float:
        """The phase's loss on (up to 1024 of) the held-out windows."""
        x, m, c = (None if t is None else t[:1024] for t in self.val)
        loss, _ = self.model(phase, x, None, c, m)
        return float(loss)

    @torch.no_grad()
    def quality(self) -> float:
        """:func:`quality_score` of (up to 1000) samples against the complete held-out windows.

        Samples use their own seeded generator, so scoring never changes the training's random stream.
        With ``ema_decay`` they come from the averaged weights, as best.pt's samples will.
        """
        x, m, c = self.val
        if m is not None:
            keep = m.flatten(1).all(dim=1)
            x, c = x[keep], None if c is None else c[keep]
        x, c = x[:1000], None if c is None else c[:1000]
        if len(x) < 2:
            return math.nan
        with self.ema.applied() if self.ema is not None else contextlib.nullcontext():
            synthetic = self.model.sample(len(x), c, generator=torch.Generator().manual_seed(self.cfg.seed + 1))
        return quality_score(x.cpu().numpy(), synthetic.float().cpu().numpy())

    # --- persistence --------------------------------------------------------------------------
    def resolved_config(self) -> dict[str, Any]:
        return {**asdict(self.cfg), "model_config": asdict(self.model.cfg)}

    def data_record(self) -> dict[str, Any]:
        d = self.data
        counts = [int((d.labels == k).sum()) for k in range(len(d.label_names))] if d.labels is not None else []
        return {
            "feature_names": list(d.feature_names),
            "units": list(d.units),
            "fps": d.fps,
            "source": d.source,
            "label_key": d.label_key,
            "label_names": list(d.label_names),
            "label_counts": counts,
            "groups": d.groups,
            "n_windows": int(len(d.windows)),
        }

    def _payload(self) -> dict[str, Any]:
        return _cpu_copy(
            dict(
                step=self.steps_done,
                config=self.resolved_config(),
                model=self.model.state_dict(),
                ema={} if self.ema is None else self.ema.state_dict(),
                optimizers={k: o.state_dict() for k, o in self.opts.items()},
                rng=checkpoint.rng_state(self.batches),
                scaler=self.scaler.state_dict(),
                data=self.data_record(),
                train_state=json.loads(json.dumps(self.state)),
            )
        )

    def save(self, run_dir: Path, writer: CheckpointWriter | None = None, name: str = "") -> Path:
        """Checkpoint step_XXXXXXXX.pt (and last.pt), or the file ``name`` (best.pt, late_*.pt); in the
        background when given a writer."""
        ckdir = run_dir / "checkpoints"
        path = ckdir / (name or f"step_{self.steps_done:08d}.pt")
        payload, keep = self._payload(), max(1, self.cfg.keep_checkpoints)  # frozen now, written later

        def write() -> None:
            checkpoint.save(path, **payload)
            if name:
                return
            tmp = ckdir / (checkpoint.LAST + ".tmp")
            tmp.unlink(missing_ok=True)
            tmp.symlink_to(path.name)
            os.replace(tmp, ckdir / checkpoint.LAST)
            for old in sorted(ckdir.glob("step_*.pt"))[:-keep]:
                old.unlink()

        if writer is None:
            write()
        else:
            writer.submit(write)
        return path

    def release(self) -> None:
        """Drop the DistributedDataParallel wrapper, whose reducer holds the process group, so that it is
        gone before the group is destroyed. Left to the interpreter's exit, it outlived its gloo group
        and aborted the process ("terminate called without an active exception") in about 1 run of 3
        under torchrun with torch 2.16; the weights stay in ``self.model``."""
        if self.net is not self.model:
            self.net = self.model
            gc.collect()  # the wrapper's hooks hold it in reference cycles

    def restore(self, payload: dict[str, Any]) -> None:
        self.model.load_state_dict(payload["model"])
        if self.ema is not None:
            self.ema.load_state_dict(payload.get("ema") or {})  # none yet: it starts again at the next joint step
        for name, opt in self.opts.items():
            opt.load_state_dict(payload["optimizers"][name])
        self._lr = None  # the loaded groups carry the saved rate; the next step sets its phase's
        checkpoint.set_rng_state(payload["rng"], self.batches)
        if self.rank:  # other processes continue with their own, step-dependent stream
            self.batches.manual_seed(self.cfg.seed + 7919 * self.rank + payload["step"])
        self.steps_done = int(payload["step"])
        self.state.update(payload.get("train_state") or {})


def run(
    trainer: Trainer,
    run_dir: Path,
    stop_at: int | None = None,
    progress: bool | None = None,
    started: float | None = None,
) -> Path:
    """Step the trainer to the end (or to global step ``stop_at``), logging and checkpointing on rank 0.

    Besides the iterations, a phase ends at its budget deadline (:class:`Budget`) or, with
    ``early_stop``, when its held-out loss has not improved by 1 % for ``patience`` checks. In the joint
    phase, every ``quality_every`` steps the quality score is logged and a better one saves best.pt.
    """
    cfg, lead, st = trainer.cfg, trainer.rank == 0, trainer.state
    end = math.inf if stop_at is None else stop_at
    if progress is None:
        progress = lead and sys.stderr.isatty()
    log = LossLog(run_dir, trainer.steps_done) if lead else None
    budget = Budget(cfg.budget_minutes, tuple(cfg.budget_split))
    writer = CheckpointWriter()
    # The run's clock starts at ``started`` (train() passes its own start, so data loading counts too).
    start_step, t0, saved_at = trainer.steps_done, started or time.perf_counter(), -1
    elapsed0 = st["elapsed_s"]
    now = lambda: elapsed0 + time.perf_counter() - t0  # noqa: E731 (run time, over all calls)
    tm = st["timings"]

    def timed(key: str, fn: Any) -> Any:
        t = time.perf_counter()
        try:
            return fn()
        finally:
            tm[key] += time.perf_counter() - t

    with progress_bars(bool(progress and lead)) as bars:
        tasks = {
            p: bars.add_task(
                p,
                total=cfg.iterations,
                losses="",
                completed=min(max(trainer.steps_done - st["phase_starts"][i], 0), cfg.iterations),
            )
            for i, p in enumerate(PHASES)
        }
        shown, longest = "", 0.0  # longest: the slowest step, what a budget may overrun by
        tm["setup"] += time.perf_counter() - t0  # data loading, model building, logs (counted in the budget)
        while not trainer.finished and trainer.steps_done < end:
            t_step = time.perf_counter()
            upcoming = trainer.where(trainer.steps_done)[0]
            if budget.total > 0 and upcoming == "joint":  # for joint_lr_decay
                t_joint = st["phase_start_s"][2]
                trainer.joint_clock = (now() - t_joint) / max(budget.total - t_joint, 1e-9)
            phase, it, parts = timed(upcoming, trainer.step)
            longest = max(longest, time.perf_counter() - t_step)
            p, s = PHASES.index(phase), trainer.steps_done
            extra: dict[str, float] = {}
            reason = "iterations" if it == cfg.iterations - 1 else ""
            if trainer.val is not None and p < 2 and cfg.early_stop and (it + 1) % max(1, cfg.val_every) == 0:
                extra["val"] = v = timed("validation", lambda phase=phase: trainer.validation_loss(phase))
                if v < st["val_best"] * 0.99:
                    st["val_best"], st["val_bad"] = v, 0
                else:
                    st["val_bad"] += 1
                    if st["val_bad"] >= cfg.patience:
                        reason = reason or "plateau"
            t_now = now()
            if not reason and t_now >= budget.deadline(p, st["phase_start_s"][p]):
                reason = "budget"
            if (
                trainer.val is not None
                and p == 2
                and cfg.quality_every
                and ((it + 1) % cfg.quality_every == 0 or reason)
            ):  # and at the end: a budget run always has a best
                extra["quality"] = q = timed("quality", trainer.quality)
                eligible = trainer.joint_progress(it + 1) >= cfg.quality_from or bool(reason)
                if lead and q < st["best_score"] and eligible:
                    st["best_score"], st["best_step"] = q, s
                    timed("checkpoints", lambda: trainer.save(run_dir, writer, checkpoint.BEST))
            if lead and p == 2 and late_due(cfg, st["late_saved"], trainer.joint_progress(it + 1), bool(reason)):
                st["late_saved"].append(s)  # the averaged weights of this step, one member of the mixture
                timed("checkpoints", lambda s=s: trainer.save(run_dir, writer, checkpoint.late_name(s)))
            logged = s % max(1, cfg.log_every) == 0 or bool(reason) or bool(extra)
            if logged:  # the only place the losses are read back from the device
                parts = {k: float(v) for k, v in parts.items()}
                parts.update(extra)
                shown = loss_text(parts) + (f" best={st['best_score']:.4g}" if p == 2 and st["best_step"] >= 0 else "")
                if log is not None:
                    log.write(s, phase, it, parts)
            bars.update(tasks[phase], advance=1, losses=shown)
            st["elapsed_s"] = t_now
            if reason:
                trainer.end_phase(reason, t_now)
            if lead:
                for minute in cfg.snapshot_minutes:
                    if minute not in st["snapshots_done"] and (t_now >= 60 * minute or trainer.finished):
                        st["snapshots_done"].append(minute)
                        writer.wait()
                        best = run_dir / "checkpoints" / checkpoint.BEST
                        target = run_dir / "checkpoints" / f"best_at_{minute:g}min.pt"
                        if best.exists():
                            shutil.copyfile(best, target)
                        else:
                            trainer.save(run_dir, None)
                            shutil.copyfile(checkpoint.resolve(run_dir), target)
                if cfg.checkpoint_every and s % cfg.checkpoint_every == 0:
                    timed("checkpoints", lambda: trainer.save(run_dir, writer))
                    saved_at = s
    wall = time.perf_counter() - t0
    if lead and saved_at != trainer.steps_done:
        trainer.save(run_dir)
    writer.wait()
    in_sync = replicas_in_sync(trainer.model) if trainer.world > 1 else True
    if log is not None:
        log.close()
        starts = st["phase_starts"] + [trainer.total_steps]
        steps = {ph: max(0, min(trainer.steps_done, starts[i + 1]) - starts[i]) for i, ph in enumerate(PHASES)}
        summary = {
            "steps_done": trainer.steps_done,
            "total_steps": trainer.total_steps,
            "finished": trainer.finished,
            "world_size": trainer.world,
            "replicas_in_sync": in_sync,
            "wall_s_this_call": wall,
            "steps_per_s": (trainer.steps_done - start_step) / max(wall, 1e-9),
            "device": str(trainer.device),
            "torch": torch.__version__,
            "budget_minutes": cfg.budget_minutes,
            "elapsed_s": st["elapsed_s"],
            "steps": steps,
            "stopped": dict(zip(PHASES, st["stopped"])),
            "best_score": None if st["best_step"] < 0 else st["best_score"],
            "best_step": None if st["best_step"] < 0 else st["best_step"],
            "time_s": dict(tm),
            "longest_step_s": longest,
        }
        (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        if cfg.budget_minutes or cfg.early_stop:
            print(where_the_time_went(summary), file=sys.stderr)
    return run_dir


class TrainingInterrupted(PsgError):
    """SIGINT or SIGTERM stopped training between two steps; a checkpoint of that step was saved."""

    def __init__(self, signum: int, run_dir: Path, step: int, total: int, checkpoint_path: Path | None):
        self.signum, self.run_dir, self.step, self.total, self.checkpoint_path = (
            signum,
            run_dir,
            step,
            total,
            checkpoint_path,
        )
        super().__init__(f"stopped by {signal.Signals(signum).name} at step {step}/{total}")

    @property
    def exit_code(self) -> int:
        return 128 + self.signum  # 130 for SIGINT, 143 for SIGTERM, as a shell reports it


def run_interruptibly(
    trainer: Trainer,
    run_dir: Path,
    stop_at: int | None = None,
    progress: bool | None = None,
    started: float | None = None,
) -> Path:
    """:func:`run`, but SIGINT/SIGTERM end it cleanly: the step under way finishes, a checkpoint of it
    is saved (rank 0), and :class:`TrainingInterrupted` says how to resume. A second signal aborts at once.
    Signal handlers can only be set in the main thread; elsewhere this is plain :func:`run`."""
    if threading.current_thread() is not threading.main_thread():
        return run(trainer, run_dir, stop_at, progress, started)
    pending: list[int] = []

    def request(signum: int, _frame: Any) -> None:
        if pending:  # asked twice: do not wait for the step
            raise KeyboardInterrupt
        pending.append(signum)

    step = trainer.step

    def step_then_check() -> tuple[str, int, dict[str, float]]:
        out = step()
        if pending:  # between two steps: weights, optimisers and RNGs all belong to steps_done
            raise TrainingInterrupted(pending[0], run_dir, trainer.steps_done, trainer.total_steps, None)
        return out

    previous = {s: signal.signal(s, request) for s in (signal.SIGINT, signal.SIGTERM)}
    trainer.step = step_then_check  # type: ignore[method-assign]
    try:
        return run(trainer, run_dir, stop_at, progress, started)
    except TrainingInterrupted as stop:
        stop.checkpoint_path = trainer.save(run_dir) if trainer.rank == 0 else None
        raise
    finally:
        trainer.step = step  # type: ignore[method-assign]
        for s, h in previous.items():
            signal.signal(s, h)


def where_the_time_went(summary: dict[str, Any]) -> str:
    """One line per phase and overhead: seconds, steps, why it stopped."""
    t, lines = summary["time_s"], [f"run time {summary['elapsed_s']:.1f} s (budget {summary['budget_minutes']:g} min):"]
    for ph in PHASES:
        lines.append(
            f"  {ph:<11}{t[ph]:8.1f} s  {summary['steps'][ph]:7d} steps  stopped: {summary['stopped'][ph] or '-'}"
        )
    for k in ("setup", "validation", "quality", "checkpoints"):
        lines.append(f"  {k:<11}{t[k]:8.1f} s")
    if summary["best_step"] is not None:
        lines.append(f"  best quality {summary['best_score']:.4f} at step {summary['best_step']} (checkpoints/best.pt)")
    return "\n".join(lines)


def replicas_in_sync(model: torch.nn.Module) -> bool:
    """True when every process holds bit-identical weights (what DDP must guarantee)."""
    flat = torch.cat([p.detach().flatten() for p in model.parameters()])
    hi, lo = flat.clone(), flat.clone()
    dist.all_reduce(hi, op=dist.ReduceOp.MAX)
    dist.all_reduce(lo, op=dist.ReduceOp.MIN)
    return bool(torch.equal(hi, lo))


@contextlib.contextmanager
def _process_group(cfg: TrainConfig) -> Iterator[None]:
    """The device's numeric settings, and the process group when launched by torchrun (destroyed at
    the end if we created it)."""
    if cfg.device.startswith("cuda"):
        torch.backends.cuda.matmul.allow_tf32 = cfg.tf32  # off unless asked: the paper presets stay float32
        torch.backends.cudnn.allow_tf32 = cfg.tf32
        torch.backends.cudnn.benchmark = False  # the same kernels every run, for reproducible resumes
    if "WORLD_SIZE" not in os.environ or dist.is_initialized():  # torchrun sets it, also for one process
        yield
        return
    if cfg.device.startswith("cuda"):
        cfg.device = f"cuda:{int(os.environ.get('LOCAL_RANK', '0'))}"
        torch.cuda.set_device(torch.device(cfg.device))
    dist.init_process_group("nccl" if cfg.device.startswith("cuda") else "gloo")
    try:
        yield
    finally:
        dist.destroy_process_group()


def train(
    cfg: TrainConfig,
    *,
    data: WindowSet | None = None,
    stop_at: int | None = None,
    progress: bool | None = None,
    started: float | None = None,
) -> Path:
    """Train from scratch into ``cfg.out``; returns the run directory. ``stop_at`` pauses at a global step;
    ``started`` (a ``time.perf_counter()`` value, default now) is when the run's clock and budget start."""
    run_dir = Path(cfg.out)
    if (run_dir / "checkpoints" / checkpoint.LAST).exists():
        raise FileExistsError(f"{run_dir} already holds a run: use --resume {run_dir} or another --out")
    started = time.perf_counter() if started is None else started
    with torch_threads(cfg.threads), _process_group(cfg):  # the caller's thread count comes back
        data = data or load_windows(
            cfg.data, cfg.seq_len, label_key=cfg.label_key, seed=cfg.seed, keep_gaps=cfg.keep_gaps
        )
        trainer = Trainer(cfg, data)
        if trainer.rank == 0:
            run_dir.mkdir(parents=True, exist_ok=True)
            (run_dir / "config.json").write_text(json.dumps(trainer.resolved_config(), indent=2) + "\n")
        try:
            return run_interruptibly(trainer, run_dir, stop_at, progress, started)
        finally:
            trainer.release()  # before _process_group destroys the group


def config_from_checkpoint(payload: dict[str, Any]) -> TrainConfig:
    known = {f.name for f in fields(TrainConfig)}
    values = {k: v for k, v in payload["config"].items() if k in known}
    for key in ("betas", "budget_split"):
        if key in values:
            values[key] = tuple(values[key])
    return TrainConfig(**values)


def resume(
    run_dir: Path | str,
    *,
    data: WindowSet | None = None,
    stop_at: int | None = None,
    progress: bool | None = None,
    device: str | None = None,
) -> Path:
    """Continue a run exactly where its last checkpoint stopped (same batches, noise and optimiser state)."""
    run_dir = Path(run_dir)
    payload = checkpoint.load(run_dir)
    cfg = config_from_checkpoint(payload)
    cfg.out = str(run_dir)
    if device:
        cfg.device = device
    with torch_threads(cfg.threads), _process_group(cfg):
        data = data or load_windows(
            cfg.data, cfg.seq_len, label_key=cfg.label_key, seed=cfg.seed, keep_gaps=cfg.keep_gaps
        )
        rec = payload["data"]
        if data.windows.shape[2] != len(rec["feature_names"]) or len(data.windows) != rec["n_windows"]:
            raise DataError(
                f"the data of {run_dir} changed: {len(data.windows)} windows x {data.windows.shape[2]} "
                f"features now, {rec['n_windows']} x {len(rec['feature_names'])} when training started"
            )
        trainer = Trainer(cfg, data, MinMaxScaler.from_state_dict(payload["scaler"]))
        trainer.restore(payload)
        try:
            return run_interruptibly(trainer, run_dir, stop_at, progress)
        finally:
            trainer.release()  # before _process_group destroys the group
