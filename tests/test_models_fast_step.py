"""The fused joint iteration is the reference one, faster: same losses and weights on a fixed seed."""

from __future__ import annotations

import pytest

from _models_util import assert_same_training, labelled_levels
from psg.gan import train as T
from psg.gan.data import load_windows


@pytest.mark.parametrize("model", ["timegan", "ttgan", "cttgan"])
@pytest.mark.parametrize("threshold", [0.15, -1.0])  # the protocol's gate, and a discriminator step every time
def test_fast_joint_iteration_matches_the_reference(model: str, threshold: float) -> None:
    if model == "cttgan":
        data, seq_len = labelled_levels(), 6
    else:
        data, seq_len = load_windows("sines", 8), 8
    runs = {}
    for fast in (False, True):
        cfg = T.make_config(
            model, "tiny", data="memory", out="", seq_len=seq_len, iterations=4, fast_step=fast, d_threshold=threshold
        )
        tr = T.Trainer(cfg, data)
        losses = [tr.step()[2] for _ in range(12)]  # 4 embedding, 4 supervised, 4 joint steps
        runs[fast] = losses, tr.model.state_dict()
    for a, b in zip(runs[False][0], runs[True][0]):
        assert a.keys() == b.keys()
    # the fast step's fused Adam rounds differently from the reference loop: 0.2 of a step on one bias
    assert_same_training(runs[False], runs[True])


def test_fast_step_is_the_default_and_the_paper_presets_keep_the_protocol() -> None:
    for preset in ("timegan-paper", "ttgan-paper"):
        cfg = T.make_config("timegan", preset)
        assert cfg.fast_step and cfg.holdout == 0 and not cfg.early_stop and cfg.budget_minutes == 0
    cpu = T.make_config("ttgan", "cpu")
    assert cpu.early_stop and cpu.holdout > 0 and cpu.quality_every > 0
