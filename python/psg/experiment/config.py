"""Experiment configuration and its presets (``paper`` for a GPU, ``quick`` for a CPU, ``tiny`` for tests).

The inference model's training and the GANs' training are the configs of their own modules, nested:
``cfg.inference`` is a :class:`psg.experiment.inference.InferenceTrainConfig`, ``cfg.gan`` (TTGAN and
CTTGAN) and ``cfg.timegan`` are :class:`psg.gan.train.TrainConfig`. What an experiment decides per call
(the model, window length, seed, output directory, device, threads) is set on a copy at that call.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from psg.augment import METHODS
from psg.experiment.inference import InferenceTrainConfig
from psg.gan.train import TrainConfig
from psg.gan.train import make_config as make_gan_config


@dataclass
class ExperimentConfig:
    preset: str = "paper"  # the preset the values came from (a record; the fields are what counts)
    window: int = 50  # T: steps per window (5 s at 10 Hz in the paper)
    stride: int = 1  # step between consecutive training windows
    test_stride: int = 1  # step between consecutive test windows
    train_samples: int = 9000  # training samples per scenario (the paper: 9000), the validation block included
    val_samples: int = 900  # the last of those per scenario: real validation windows shared by every condition
    test_samples: int = 3000  # test samples per scenario, the last of each scenario (the paper: 3000)
    runs: int = 5  # repetitions behind every mean ± std; run r is seeded with seed + r (paired across conditions)
    seed: int = 0  # base seed of data order, augmentation, generative and inference models
    augmentations: tuple[str, ...] = METHODS  # Half + each of these (psg.augment methods)
    per_scenario: bool = True  # experiment A: one row per scenario besides Overall
    # Inference-model training (its seed, device and threads are set per run from the fields here).
    inference: InferenceTrainConfig = field(default_factory=InferenceTrainConfig)
    # TTGAN / CTTGAN training (model, seq_len = window, seed, out, device, threads, label_key set per call).
    gan: TrainConfig = field(default_factory=lambda: make_gan_config("ttgan", "ttgan-paper"))
    timegan: TrainConfig = field(
        default_factory=lambda: make_gan_config("timegan", "timegan-paper")
    )  # the TimeGAN comparison
    predictive: bool = True  # experiment A: also train TimeGAN, score both GANs' TSTR predictive scores, t-SNE
    predictive_epochs: int = 100  # epochs of the TTGAN-protocol predictive score
    predictive_iterations: int = 5000  # iterations of the TimeGAN-protocol predictive score
    fractions: tuple[float, ...] = (1.0, 0.5, 0.25, 0.125)  # compensation: shares of the training data kept
    skew_behaviours: tuple[str, ...] = ()  # experiment B: behaviours to skew; () = every behaviour in the data
    skew_fraction: float = 0.5  # experiment B: share of that behaviour's training data removed
    tsne_points: int = 1000  # windows per set in the t-SNE figure
    device: str = "cpu"  # torch device for every model (overrides the nested configs')
    threads: int = 1  # torch CPU threads (1 avoids oversubscribing a shared machine; 0 = torch's default)
    # Trainings run side by side, each in a forked process of `threads` threads (psg.experiment.jobs); results
    # do not depend on it. 1 = one after another in this process; 0 = one per CPU core.
    workers: int = 1

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


# Inference training: AdamW, early stopping on the shared real validation block with the best weights restored,
# the same optimiser steps for every training set. The default schedule (2 warm-up epochs, cosine decay, gradient
# norm clipped at 1) is InferenceTrainConfig's; `quick` overrides it with what measured best (docs/experiments.md).
# Both GANs of `quick`: psg.train's `cpu` preset (TTGAN at its d_model 32 x 1 width since docs/experiments.md,
# "Experiment A with the `cpu` preset's TTGAN width") for 1.5 minutes, without the weight average or the decay.
# They keep the preset's sliced term: in 6 paired seeds of experiment A it lowered Synthetic's force NRMSE from
# 19.0 to 11.3 % (lower on 6 of 6) and left Mixed unchanged (docs/experiments.md, "Experiment A with the sliced
# distance"). Both GAN configs are resolved as TTGAN's and TimeGAN's, so experiment B's CTTGAN has it too.
QUICK_GAN: dict[str, Any] = dict(
    preset="cpu",
    budget_minutes=1.5,
    ema_decay=0.0,
    joint_lr_decay=0.0,
    log_every=50,
    checkpoint_every=0,
)

PRESETS: dict[str, dict[str, Any]] = {
    # The paper's sizes and full training; meant for a GPU.
    "paper": dict(
        threads=0,
        inference=dict(preset="paper", max_epochs=100, batches_per_epoch=100, batch_size=128, lr=3e-3, patience=20),
    ),
    # The paper's split (first 9000 / last 3000 samples per scenario, the last 900 training samples the
    # validation block) with CPU-sized models. The inference model is trained on Overall only (per-scenario
    # rows score those models on each scenario's test windows), every set with the same optimiser steps
    # (45 epochs x 50 mini-batches of 32 = 2250 steps, constant lr 6e-3, no clipping: on emulator data this
    # scored best; warm-up + cosine at peak 3e-3 with clipping under-trained, docs/experiments.md). 3 runs: 5 do not fit in 20 minutes on 2 cores (about 13 CPU minutes per seed,
    # docs/experiments.md). Each GAN (TTGAN and TimeGAN per seed) trains with psg.train's `cpu` preset for a
    # 1.5-minute wall-time budget (24-step windows, TimeGAN's length) and is sampled from its best checkpoint: with
    # the trainings side by side that keeps A near 20 minutes on 2 cores (2 minutes took 22.9 minutes with the
    # fused kernels; the work is 45 CPU minutes, of which the GANs are 12 and the inference trainings 31).
    # The GANs sample their own weights, not the `cpu` preset's weight average: at 1.5 minutes the average
    # made the synthetic windows worse (Synthetic 27.7 against 17.9 % force NRMSE, docs/experiments.md).
    "quick": dict(
        window=24,
        train_samples=9000,
        val_samples=900,
        test_samples=3000,
        stride=2,
        test_stride=4,
        runs=3,
        per_scenario=False,
        workers=0,
        inference=dict(
            preset="quick",
            max_epochs=45,
            batches_per_epoch=50,
            batch_size=32,
            lr=6e-3,
            schedule="constant",
            warmup_epochs=0.0,
            grad_clip=0.0,
            patience=8,
        ),
        gan=dict(QUICK_GAN),
        timegan=dict(QUICK_GAN),
        predictive_epochs=10,
        predictive_iterations=200,
        tsne_points=300,
    ),
    # Seconds-long end-to-end run for the test suite; its numbers mean nothing.
    "tiny": dict(
        window=12,
        train_samples=80,
        val_samples=20,
        test_samples=30,
        stride=2,
        test_stride=3,
        runs=2,
        per_scenario=False,
        inference=dict(
            preset="quick",
            model_args=dict(hidden=8),
            max_epochs=3,
            patience=2,
            batch_size=32,
            lr=1e-2,
            warmup_epochs=0.5,
        ),
        gan=dict(preset="tiny", iterations=4, batch_size=16, log_every=2, checkpoint_every=0),
        timegan=dict(preset="tiny", iterations=4, batch_size=16, log_every=2, checkpoint_every=0),
        predictive_epochs=1,
        predictive_iterations=5,
        fractions=(1.0, 0.5),
        tsne_points=60,
    ),
}

NESTED = ("inference", "gan", "timegan")


def _nested(name: str, values: dict[str, Any]) -> Any:
    if name == "inference":
        return InferenceTrainConfig(**values)
    values = dict(values)
    return make_gan_config("timegan" if name == "timegan" else "ttgan", values.pop("preset", None), **values)


def make_config(preset: str, **overrides: Any) -> ExperimentConfig:
    """Preset values, then explicit overrides (None means "not given"). A nested config is given as a
    dict of its fields (merged over the preset's) or as the config object itself."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose from {sorted(PRESETS)}")
    given = {k: v for k, v in overrides.items() if v is not None}
    values = {k: v for k, v in {**PRESETS[preset], **given}.items() if k not in NESTED}
    for name in NESTED:
        override = given.get(name)
        if override is not None and not isinstance(override, dict):
            values[name] = override  # a ready config
        else:
            values[name] = _nested(name, {**PRESETS[preset].get(name, {}), **(override or {})})
    return ExperimentConfig(preset=preset, **values)
