"""Weight averaging (psg.gan.ema): the formula, the swap, and that training, scoring, best.pt and resume
agree about which weights are the averaged ones."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
import torch

from psg.gan import checkpoint
from psg.gan import train as T
from psg.gan.data import load_windows
from psg.gan.ema import SAMPLING_NETS, WeightAverage
from psg.gan.generate import load_run
from psg.models import build_model


def _model() -> torch.nn.Module:
    torch.manual_seed(0)
    return build_model("timegan", n_features=3, seq_len=6, hidden=4, num_layers=2)


def _shift(model: torch.nn.Module, by: float) -> None:
    with torch.no_grad():
        for p in model.parameters():
            p.add_(by)


def test_the_average_follows_its_formula_over_the_sampling_nets_only() -> None:
    model = _model()
    avg = WeightAverage(model, decay=0.75)
    assert avg.state_dict() == {}
    assert {n.split(".", 1)[0] for n in avg.names} == set(SAMPLING_NETS)
    avg.update(0)  # starts at the weights
    live = dict(model.named_parameters())
    for n, d in ((1, 2 / 11), (1000, 0.75)):  # warm-up, then the decay itself
        assert avg.decay_at(n) == pytest.approx(d)
        start = {k: v.clone() for k, v in avg.state_dict().items()}
        _shift(model, 1.0)
        avg.update(n)
        for name, shadow in avg.state_dict().items():
            torch.testing.assert_close(shadow, d * start[name] + (1 - d) * live[name].detach())
    with pytest.raises(ValueError, match="decay"):
        WeightAverage(model, decay=1.0)


def test_applied_swaps_the_average_in_and_always_back() -> None:
    model = _model()
    avg = WeightAverage(model, decay=0.5)
    avg.update(0)
    _shift(model, 2.0)
    own = {k: v.clone() for k, v in model.state_dict().items()}
    with avg.applied():
        held = model.state_dict()
        for name, shadow in avg.state_dict().items():
            assert torch.equal(held[name], shadow)
        assert torch.equal(held["embedder.head.weight"], own["embedder.head.weight"])  # not averaged: untouched
    with pytest.raises(RuntimeError, match="inside"), avg.applied():
        raise RuntimeError("inside")
    assert all(torch.equal(model.state_dict()[k], v) for k, v in own.items())


def _cfg(out: Path, **kw) -> T.TrainConfig:
    return T.make_config(
        "timegan", "tiny", data="sines", out=str(out), iterations=10, holdout=0.2, quality_every=2, **kw
    )


def test_the_average_is_a_shadow_and_best_pt_holds_the_weights_it_scored(tmp_path: Path) -> None:
    plain = T.train(_cfg(tmp_path / "plain"), progress=False)
    avg = T.train(_cfg(tmp_path / "avg", ema_decay=0.9), progress=False)
    a, b = checkpoint.load(plain), checkpoint.load(avg)
    assert a["ema"] == {} and b["ema"]
    assert all(torch.equal(a["model"][k], b["model"][k]) for k in a["model"])  # training itself is unchanged

    with (avg / "losses.csv").open(newline="") as f:
        scores = {int(r["step"]): float(r["quality"]) for r in csv.DictReader(f) if r["quality"]}
    best = checkpoint.load(avg / "checkpoints" / "best.pt")
    assert best["step"] == min(scores, key=scores.get) and best["ema"]
    # The averaged weights of best.pt score what training logged; its raw weights do not.
    tr = T.Trainer(_cfg(tmp_path / "x"), load_windows("sines", 8))
    tr.model.load_state_dict(best["model"])
    raw = tr.quality()
    tr.model.load_state_dict({**best["model"], **best["ema"]})
    assert tr.quality() == pytest.approx(scores[best["step"]], rel=1e-6)
    assert raw != pytest.approx(scores[best["step"]], rel=1e-6)
    # load_run samples from the averaged weights.
    gen = load_run(avg)
    for name, shadow in best["ema"].items():
        assert torch.equal(gen.model.state_dict()[name], shadow)


def test_a_resumed_run_carries_the_average_on(tmp_path: Path) -> None:
    full = T.train(_cfg(tmp_path / "full", ema_decay=0.9), progress=False)
    part = T.train(_cfg(tmp_path / "part", ema_decay=0.9), stop_at=25, progress=False)  # inside the joint phase
    assert checkpoint.load(part)["ema"]
    T.resume(part, progress=False)
    a, b = checkpoint.load(full)["ema"], checkpoint.load(part)["ema"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
