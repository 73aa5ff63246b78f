"""Helpers shared by the dataset tests: small synthetic gripper datasets and recorders."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

from psg.dataset import DatasetWriter, QualitySpec, write_dataset
from psg.dataset.features import GRIPPER

SCENARIOS = ["osc-free", "osc-tip", "rand-free", "rand-tip"]
COLLECT_QUALITY = QualitySpec(duty_channels=3, sources=("device", "loadcell", "mocap"), device_time=True)


def dataset_cli(*args: object, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """``python -m psg.dataset ARGS`` in its own process, output captured as text."""
    return subprocess.run(
        [sys.executable, "-m", "psg.dataset", *map(str, args)], capture_output=True, text=True, cwd=cwd
    )


def labels_for(scenario: str) -> dict:
    act, beh = scenario.split("-")
    return {
        "scenario": scenario,
        "behaviour": beh,
        "actuation": {"pattern": {"osc": "oscillatory", "rand": "random"}[act]},
        "seed": 1,
    }


def synthetic(root: Path, lengths=(60, 60, 60, 60), seed: int = 0) -> tuple[Path, list[np.ndarray]]:
    """A four-scenario gripper dataset written with write_dataset; returns (root, arrays)."""
    rng = np.random.default_rng(seed)
    arrays = [rng.normal(size=(n, GRIPPER.n_features)) for n in lengths]
    labels = [labels_for(SCENARIOS[i % 4]) for i in range(len(lengths))]
    write_dataset(root, arrays, GRIPPER.names, GRIPPER.units, 10.0, labels)
    return root, arrays


def record_rows(rec, n: int, start: int = 0, rng=None) -> np.ndarray:
    """Add n synthetic rows (all quality columns) to an EpisodeRecorder; returns the features."""
    rng = rng or np.random.default_rng(start)
    feats = rng.normal(size=(n, GRIPPER.n_features))
    fi = np.arange(start, start + n)
    rec.add(
        feats,
        {
            "frame_index": fi,
            "timestamp": fi / 10.0,
            "device_time_us": 1_000 + fi * 100_000,
            "duty_1": 0.5,
            "duty_2": 0.6,
            "duty_3": 0.7,
            "age_device_ms": 1.0,
            "age_loadcell_ms": 2.0,
            "age_mocap_ms": 3.0,
        },
    )
    return feats


def open_writer(
    root: Path, *, resume: bool = False, fps: float = 10.0, calibration_hash: str = "cal-1"
) -> DatasetWriter:
    return DatasetWriter(root, fps=fps, quality=COLLECT_QUALITY, calibration_hash=calibration_hash, resume=resume)
