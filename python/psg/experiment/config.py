"""Experiment configuration and its presets (``paper`` for a GPU, ``quick`` for a CPU, ``tiny`` for tests)."""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from psg.augment import METHODS


@dataclass
class ExperimentConfig:
    preset: str = "paper"  # the preset the values came from (a record; the fields are what counts)
    window: int = 50  # T: steps per window (5 s at 10 Hz in the paper)
    stride: int = 1  # step between consecutive training windows
    test_stride: int = 1  # step between consecutive test windows
    train_samples: int = 9000  # training samples per scenario (the paper: 9000)
    test_samples: int = 3000  # test samples per scenario, the last of each scenario (the paper: 3000)
    runs: int = 5  # repetitions behind every mean ± std; run r is seeded with seed + r
    seed: int = 0  # base seed of data order, augmentation, generative and inference models
    augmentations: tuple[str, ...] = METHODS  # Half + each of these (psg.augment methods)
    per_scenario: bool = True  # experiment A: one row per scenario besides Overall
    inference_preset: str = "paper"  # psg.models.inference preset ("paper", "authors_checkpoint", "quick")
    inference_args: dict[str, Any] = field(default_factory=dict)  # overrides of that preset (hidden, cell, ...)
    max_epochs: int = 100  # inference training: epoch limit (early stopping usually ends it sooner)
    batches_per_epoch: int = 0  # inference training: mini-batches per epoch, equal for every set (0 = one pass)
    patience: int = 10  # inference training: early-stopping patience in epochs
    batch_size: int = 128  # inference training: windows per mini-batch
    lr: float = 1e-3  # inference training: Adam learning rate
    gan_preset: str = "ttgan-paper"  # psg.train preset of TTGAN and CTTGAN
    timegan_preset: str = "timegan-paper"  # psg.train preset of the TimeGAN comparison
    gan_iterations: int | None = None  # iterations per GAN phase; None = the preset's
    gan_args: dict[str, Any] = field(default_factory=dict)  # further TrainConfig overrides (batch_size, model_args)
    predictive_epochs: int = 100  # epochs of the TTGAN-protocol predictive score
    predictive_iterations: int = 5000  # iterations of the TimeGAN-protocol predictive score
    fractions: tuple[float, ...] = (1.0, 0.5, 0.25, 0.125)  # compensation: shares of the training data kept
    skew_behaviours: tuple[str, ...] = ()  # experiment B: behaviours to skew; () = every behaviour in the data
    skew_fraction: float = 0.5  # experiment B: share of that behaviour's training data removed
    tsne_points: int = 1000  # windows per set in the t-SNE figure
    device: str = "cpu"  # torch device for every model
    threads: int = 1  # torch CPU threads (1 avoids oversubscribing a shared machine)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


PRESETS: dict[str, dict[str, Any]] = {
    # The paper's sizes and full training; meant for a GPU.
    "paper": dict(threads=0),
    # The paper's split (first 9000 / last 3000 samples per scenario) with CPU-sized models: the whole of
    # experiment A in about 15 minutes on a 2-core CPU. The inference model is trained on Overall only
    # (per-scenario rows score those models on each scenario's test windows) with 50 mini-batches of 32 per
    # epoch whatever the set's size, at most 45 epochs: on emulator data its validation loss reaches its
    # plateau after about 2000 Adam steps at lr 6e-3 (1000 steps at 3e-3 left some seeds stuck at 3x the
    # loss). Each GAN (3 TTGAN + 3 TimeGAN) trains with psg.train's `cpu` preset for a 1-minute wall-time
    # budget (24-step windows, TimeGAN's length) and is sampled from its best checkpoint.
    "quick": dict(
        window=24, train_samples=9000, test_samples=3000, stride=2, test_stride=4, runs=3, per_scenario=False,
        inference_preset="quick", max_epochs=45, batches_per_epoch=50, patience=8, batch_size=32, lr=6e-3,
        gan_preset="cpu", timegan_preset="cpu", gan_iterations=None,
        gan_args=dict(budget_minutes=1.0, log_every=50, checkpoint_every=0),
        predictive_epochs=10, predictive_iterations=300, tsne_points=300,
    ),
    # Seconds-long end-to-end run for the test suite; its numbers mean nothing.
    "tiny": dict(
        window=12, train_samples=80, test_samples=30, stride=2, test_stride=3, runs=2, per_scenario=False,
        inference_preset="quick", inference_args=dict(hidden=8), max_epochs=3, patience=2, batch_size=32,
        lr=1e-2, gan_preset="tiny", timegan_preset="tiny", gan_iterations=4,
        gan_args=dict(batch_size=16, log_every=2, checkpoint_every=0), predictive_epochs=1,
        predictive_iterations=5, fractions=(1.0, 0.5), tsne_points=60,
    ),
}


def make_config(preset: str, **overrides: Any) -> ExperimentConfig:
    """Preset values, then explicit overrides (None means "not given")."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose from {sorted(PRESETS)}")
    values = {**PRESETS[preset], **{k: v for k, v in overrides.items() if v is not None}}
    return ExperimentConfig(preset=preset, **values)
