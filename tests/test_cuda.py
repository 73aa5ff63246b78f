"""The GPU path: device placement, CUDA checkpoints on the CPU, exact resume, torchrun with nccl.

The ``cuda`` variants are marked ``cuda`` (``pytest -m cuda``, run by ``scripts/gpu-check.sh``) and skip
where torch sees no CUDA device. The ``cpu`` variants run the same checks in the ordinary suite, so the
checks themselves are proven wherever the suite runs. The bodies are in ``_device_checks.py``.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from _device_checks import CHECKS

ON_CUDA = pytest.param(
    "cuda",
    marks=[
        pytest.mark.cuda,
        pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device (torch.cuda.is_available() is False)"),
    ],
)
DEVICES = [ON_CUDA, "cpu"]


@pytest.mark.parametrize("device", DEVICES)
def test_data_weights_and_optimiser_state_live_on_the_device(tmp_path: Path, device: str) -> None:
    CHECKS["device_placement"](tmp_path, device)


@pytest.mark.parametrize("device", DEVICES)
def test_a_checkpoint_saved_on_the_device_loads_and_resumes_on_cpu(tmp_path: Path, device: str) -> None:
    CHECKS["checkpoint_loads_on_cpu"](tmp_path, device)


@pytest.mark.parametrize("device", DEVICES)
def test_resume_on_the_device_is_exact(tmp_path: Path, device: str) -> None:
    CHECKS["exact_resume"](tmp_path, device)


@pytest.mark.parametrize("device", DEVICES)
def test_torchrun_with_one_process_forms_a_process_group(tmp_path: Path, device: str) -> None:
    CHECKS["torchrun_one_process"](tmp_path, device)
