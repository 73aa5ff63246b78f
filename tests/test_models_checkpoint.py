"""Checkpoints load with weights_only=True; anything needing arbitrary unpickling is refused."""

from __future__ import annotations

import os
import random
from pathlib import Path

import numpy as np
import pytest
import torch

from psg.gan import checkpoint
from psg.gan.generate import main as generate_main


class _Payload:
    """Unpickling this object would create a directory: proof that code ran."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (os.mkdir, (str(self.marker),))


def test_a_pickled_payload_is_refused_and_never_executed(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    marker, path = tmp_path / "pwned", tmp_path / "evil.pt"
    torch.save({"format": checkpoint.FORMAT, "model": {}, "extra": _Payload(marker)}, path)
    with pytest.raises(checkpoint.CheckpointError, match="refusing to load"):
        checkpoint.load(path)
    assert not marker.exists()
    assert generate_main([str(path), "--n", "1", "--out", str(tmp_path / "o.npy")]) == 2
    assert "refusing to load" in capsys.readouterr().err and not marker.exists()
    torch.load(path, weights_only=False)  # the payload is live: an unsafe loader would have run it
    assert marker.exists()


def test_foreign_truncated_and_missing_files_are_refused(tmp_path: Path) -> None:
    torch.save({"weights": torch.zeros(2)}, tmp_path / "foreign.pt")
    with pytest.raises(checkpoint.CheckpointError, match="not a psg GAN checkpoint"):
        checkpoint.load(tmp_path / "foreign.pt")
    (tmp_path / "short.pt").write_bytes((tmp_path / "foreign.pt").read_bytes()[:40])
    with pytest.raises(checkpoint.CheckpointError):
        checkpoint.load(tmp_path / "short.pt")
    with pytest.raises(checkpoint.CheckpointError, match="no checkpoint"):
        checkpoint.load(tmp_path / "empty_run_dir")


def test_rng_state_round_trips_through_a_weights_only_file(tmp_path: Path) -> None:
    gen = torch.Generator().manual_seed(3)
    torch.save(checkpoint.rng_state(gen), tmp_path / "rng.pt")
    draws = (torch.rand(3), np.random.rand(3), random.random(), torch.rand(3, generator=gen))
    checkpoint.set_rng_state(torch.load(tmp_path / "rng.pt", weights_only=True), gen)
    again = (torch.rand(3), np.random.rand(3), random.random(), torch.rand(3, generator=gen))
    assert torch.equal(draws[0], again[0]) and np.array_equal(draws[1], again[1])
    assert draws[2] == again[2] and torch.equal(draws[3], again[3])
