"""``psg.models.threads.torch_threads``: the one place the torch thread count is set for a block
and put back, also when the block raises."""

from __future__ import annotations

import pytest
import torch

from psg.models.threads import torch_threads


def test_sets_for_the_block_and_restores_even_on_error() -> None:
    before = torch.get_num_threads()
    other = 1 if before != 1 else 2
    with torch_threads(other):
        assert torch.get_num_threads() == other
    assert torch.get_num_threads() == before
    with pytest.raises(RuntimeError, match="boom"), torch_threads(other):
        raise RuntimeError("boom")
    assert torch.get_num_threads() == before


def test_none_or_zero_keeps_the_current_setting() -> None:
    before = torch.get_num_threads()
    for n in (None, 0):
        with torch_threads(n):
            assert torch.get_num_threads() == before
