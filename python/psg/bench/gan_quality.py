"""``python -m psg.bench gan_quality --data sines|stocks|DIR --model timegan|ttgan --budget-minutes M [--runs K] --json``

Quality reached in M minutes of wall time: train ``--model`` on ``--data`` with ``--preset`` (default
``cpu``) and ``--budget-minutes M``, then score the best checkpoint (by the training's quality score)
with the TimeGAN protocol: discriminative (2000 iterations) and predictive (5000 iterations) scores,
``--runs`` repetitions, one synthetic window per real window. One budgeted run gives several points of
the quality-against-minutes curve: the best-so-far checkpoint is copied at each of ``--snapshots``
minutes (those below M), and each copy is scored too (``--snapshot-runs`` repetitions), next to its
cheap quality score, so the output also shows whether that score ranks checkpoints like the
discriminative score. ``--best-of K`` trains K seeds side by side (``--threads`` split between them,
:mod:`psg.gan.best_of`) and scores the one with the best quality score; each snapshot is then the copy
the same rule picks at that minute, and ``best_of`` lists the candidates. With ``--mix`` it scores the
mixture of all K candidates instead (window i from candidate i % K; at a snapshot, of their copies of
that minute); ``--score-only --mix`` mixes the candidates of an earlier best-of run. A run trained with
``--set mix_late=N`` is scored as it samples, its best checkpoint and its late ones alike (``--late off``:
the best alone; the snapshots are the best-so-far copies alone either way).

Prints one JSON object (``--json``): ``data``, ``model``, ``budget_minutes``, ``wall_s``, ``threads``,
``preset``, ``steps`` {embedding, supervised, joint}, ``discriminative`` and ``predictive`` {mean, std,
...}, ``snapshots`` [{minutes, step, quality, discriminative, predictive}], ``time_s`` (where the training
time went), ``published``. It is also written to ``OUT/results.json``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import torch

from psg.gan import best_of, checkpoint
from psg.gan.data import WindowSet, load_windows
from psg.gan.evaluate import evaluate, prepare
from psg.gan.generate import late_option, load_members
from psg.gan.train import PRESETS, make_config, train

# (discriminative, predictive), lower is better; TimeGAN paper (NeurIPS 2019, Table 2) and Diffusion-TS (ICLR 2024).
PUBLISHED = {
    "sines": {"TimeGAN paper": (0.011, 0.093), "Diffusion-TS": (0.006, 0.093)},
    "stocks": {"TimeGAN paper": (0.102, 0.038), "Diffusion-TS": (0.067, 0.036), "real data (pred)": (None, 0.036)},
}
TARGETS = {"sines": (0.05, 0.10), "stocks": (0.10, 0.040)}  # issue 10's targets at M = 15, this 2-core machine


def score(target: Path | list[Path], real: WindowSet, runs: int, a: argparse.Namespace) -> dict[str, Any]:
    """The TimeGAN-protocol scores of one checkpoint (a run, a file, or several files sampled alike), on as
    many synthetic windows as there are real ones."""
    gen = load_members(target if isinstance(target, list) else [target], a.device, late=a.late)
    synthetic = WindowSet(
        gen.sample_labelled(len(real.windows), seed=a.seed)[0], real.feature_names, source="generated"
    )
    r, s = prepare(real, synthetic, "auto", a.seed)
    res = evaluate(r, s, runs=runs, seed=a.seed, disc_iterations=a.disc_iterations, pred_iterations=a.pred_iterations)
    return {k: res[k] for k in ("discriminative", "predictive", "marginal", "autocorrelation", "correlation", "wall_s")}


def _snapshot(runs: list[Path], minutes: float) -> tuple[Path, dict[str, Any], list[Path]]:
    """The best-so-far copy at ``minutes``; of several candidates, the one the best-of rule would pick then
    (and every candidate's copy, for a mixture)."""
    files = [run / "checkpoints" / f"best_at_{minutes:g}min.pt" for run in runs]
    copies = [(f, checkpoint.load(f)) for f in files]

    def kept_score(copy: tuple[Path, dict[str, Any]]) -> float:
        q = copy[1]["train_state"].get("best_score")
        return float("inf") if q is None else q

    return (*min(copies, key=kept_score), files)


def _best_of_summary(record: dict[str, Any], mix: bool) -> dict[str, Any]:
    keys = ("seed", "best_score", "best_step", "steps")
    cands = [{k: c[k] for k in keys} for c in record["candidates"]]
    chosen = next(c["seed"] for c in record["candidates"] if c["run"] == record["chosen"])
    return {"k": len(cands), "chosen_seed": chosen, "mix": mix, "candidates": cands}


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """``["batch_size=128", "model.num_layers=2"]`` -> ``{"batch_size": 128, "model_args": {"num_layers": 2}}``.

    Values are read as JSON (numbers, true/false, lists), anything else as a string. A key that is not a
    TrainConfig field (or, after ``model.``, not a field of some model config) is refused.
    """
    from dataclasses import fields as dc_fields

    from psg.gan.train import TrainConfig
    from psg.models import MODELS

    train_keys = {f.name for f in dc_fields(TrainConfig)} - {"model", "data", "out", "preset", "model_args"}
    model_keys = {f.name for _, cfg_cls, _ in MODELS.values() for f in dc_fields(cfg_cls)}
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--set wants KEY=VALUE, got {item!r}")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text
        if key.startswith("model."):
            if key[6:] not in model_keys:
                raise ValueError(f"--set {key}: no model field {key[6:]!r}; choose from {sorted(model_keys)}")
            out.setdefault("model_args", {})[key[6:]] = value
        elif key in train_keys:
            out[key] = tuple(value) if isinstance(value, list) else value
        else:
            raise ValueError(f"--set {key}: not a training field; choose from {sorted(train_keys)} or model.<field>")
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m psg.bench gan_quality", description=__doc__.split("\n\n")[1])
    p.add_argument("--data", default="sines", help="sines, stocks or a psg data-set directory")
    p.add_argument("--model", default="ttgan", choices=("timegan", "ttgan"))
    p.add_argument("--budget-minutes", type=float, default=15.0, help="wall-time budget of the training")
    p.add_argument("--preset", default="cpu", choices=sorted(PRESETS))
    p.add_argument(
        "--snapshots", type=float, nargs="*", default=[2, 5, 10], help="also score the best-so-far at these minutes"
    )
    p.add_argument("--runs", type=int, default=2, help="metric repetitions of the final model (papers: 10 / 5)")
    p.add_argument("--snapshot-runs", type=int, default=1, help="metric repetitions of each snapshot")
    p.add_argument("--disc-iterations", type=int, default=2000, help="protocol: 2000")
    p.add_argument("--pred-iterations", type=int, default=5000, help="protocol: 5000")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--device", default="cpu", help="training and sampling device (the metrics run on the CPU)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=None, help="run directory (default runs/gan_quality/DATA-MODEL-M)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a preset field (batch_size=128, lr=2e-3) or a model field (model.num_layers=2); repeatable",
    )
    p.add_argument(
        "--score-only",
        action="store_true",
        help="do not train: score OUT/run as an earlier call trained it (after scoring failed or was stopped)",
    )
    p.add_argument(
        "--best-of",
        type=int,
        default=1,
        metavar="K",
        help="train seeds SEED..SEED+K-1 side by side, --threads split between them, and score the one with the "
        "best quality score (psg.gan.best_of)",
    )
    p.add_argument(
        "--mix",
        action="store_true",
        help="with --best-of: score the mixture of all K candidates (window i from candidate i %% K), not the best "
        "one; with --score-only it mixes an earlier best-of run's candidates",
    )
    p.add_argument(
        "--late",
        choices=("on", "off"),
        default=None,
        help="a run trained with mix_late (--set mix_late=N): score its best checkpoint with its late ones (on, "
        "as it samples) or alone (off); default: as the run samples",
    )
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    a.late = late_option(a.late)
    if a.mix and a.best_of < 2 and not a.score_only:
        p.error("--mix mixes the candidates of --best-of K: give --best-of")
    try:
        overrides = parse_overrides(a.set)
    except ValueError as exc:
        p.error(str(exc))
    torch.set_num_threads(a.threads)
    name = Path(a.data).name if a.data not in ("sines", "stocks") else a.data
    out = a.out or Path("runs") / "gan_quality" / f"{name}-{a.model}-{a.budget_minutes:g}"
    seq_len = overrides.get("seq_len", PRESETS[a.preset].get("seq_len", 24))
    real = load_windows(a.data, seq_len, seed=a.seed)  # complete windows: the metrics take no gaps
    fresh = not a.score_only
    train_data = load_windows(a.data, seq_len, seed=a.seed, keep_gaps=True) if fresh and a.best_of < 2 else None
    run_dir = out / "run"  # with --best-of: the best-of directory, its candidates inside
    if a.score_only and not ((run_dir / "summary.json").is_file() or best_of.read_record(run_dir)):
        p.error(f"--score-only: {run_dir} holds no finished training (no summary.json)")
    if a.mix and a.score_only and best_of.read_record(run_dir) is None:
        p.error(f"--mix: {run_dir} is one run, not a best-of run; there are no candidates to mix")
    snaps = sorted(m for m in a.snapshots if m < a.budget_minutes)
    settings: dict[str, Any] = dict(
        data=a.data,
        out=str(run_dir),
        budget_minutes=a.budget_minutes,
        snapshot_minutes=snaps,
        seed=a.seed,
        threads=a.threads,
        device=a.device,
        checkpoint_every=0,
    )
    cfg = make_config(a.model, a.preset, **{**settings, **overrides})  # --set wins
    t0 = time.perf_counter()
    if fresh:
        shutil.rmtree(run_dir, ignore_errors=True)
        if a.best_of > 1:
            best_of.train_best_of(cfg, a.best_of, mix=a.mix, progress=False)
        else:
            train(cfg, data=train_data, progress=False)
    record = best_of.read_record(run_dir)  # None for one run
    candidates = [run_dir / c["run"] for c in record["candidates"]] if record else []
    mix = bool(record) and (a.mix or bool(record.get("mix")))  # score all candidates alike
    run_dir = best_of.chosen_run(run_dir) or run_dir
    summary = json.loads((run_dir / "summary.json").read_text())
    train_s = summary["elapsed_s"] if a.score_only else time.perf_counter() - t0
    scoring_t0 = time.perf_counter()
    final = score(candidates if mix else run_dir, real, a.runs, a)
    late = 0 if a.late is False else sum(len(checkpoint.late_files(r)) for r in (candidates if mix else [run_dir]))
    snapshots = []
    for m in snaps:
        f, st, files = _snapshot(candidates or [run_dir], m)
        s = score(files if mix else f, real, a.snapshot_runs, a)
        q = st["train_state"].get("best_score")  # inf: no score yet (the snapshot is the model of that moment)
        snapshots.append(
            {
                "minutes": m,
                "step": st["step"],
                "quality": q if q is not None and q < float("inf") else None,
                "discriminative": s["discriminative"],
                "predictive": s["predictive"],
            }
        )
    snapshots.append(
        {
            "minutes": a.budget_minutes,
            "step": summary["best_step"],
            "quality": summary["best_score"],
            "discriminative": final["discriminative"],
            "predictive": final["predictive"],
        }
    )
    target = TARGETS.get(name)
    res = {
        "data": a.data,
        "model": a.model,
        "budget_minutes": a.budget_minutes,
        "preset": a.preset,
        "overrides": overrides,
        "wall_s": train_s + time.perf_counter() - scoring_t0,
        "train_s": train_s,
        "threads": a.threads,
        "steps": summary["steps"],
        "stopped": summary["stopped"],
        "time_s": summary["time_s"],
        "best_step": summary["best_step"],
        "best_quality": summary["best_score"],
        "n_windows": len(real.windows),
        "discriminative": final["discriminative"],
        "predictive": final["predictive"],
        "marginal": final["marginal"],
        "autocorrelation": final["autocorrelation"],
        "correlation": final["correlation"],
        "metrics_runs": a.runs,
        "best_of": _best_of_summary(record, mix) if record else None,
        "late_members": late,  # mix_late checkpoints scored with the best one(s)
        "snapshots": snapshots,
        "target": None if target is None else {"discriminative": target[0], "predictive": target[1]},
        "published": PUBLISHED.get(name, {}),
        "torch": torch.__version__,
        "command": "python -m psg.bench gan_quality " + " ".join(argv if argv is not None else sys.argv[1:]),
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(res, indent=2) + "\n")
    if a.json:
        print(json.dumps(res))
        return 0
    from rich.table import Table

    from psg.util.console import print_table

    t = Table(title=f"{a.model} on {name}, {a.preset} preset, budget {a.budget_minutes:g} min, TimeGAN protocol")
    for col in ("minutes", "step", "quality", "disc", "pred"):
        t.add_column(col)
    for sn in snapshots:
        t.add_row(
            f"{sn['minutes']:g}",
            str(sn["step"]),
            f"{sn['quality']:.4f}" if sn["quality"] is not None else "-",
            f"{sn['discriminative']['mean']:.3f} ± {sn['discriminative']['std']:.3f}",
            f"{sn['predictive']['mean']:.3f} ± {sn['predictive']['std']:.3f}",
        )
    for who, (disc, pred) in PUBLISHED.get(name, {}).items():
        t.add_row(who, "published", "", "" if disc is None else f"{disc:.3f}", f"{pred:.3f}")
    print_table(t)
    return 0


if __name__ == "__main__":
    sys.exit(main())
