"""``python -m psg.bench gan_quality [--datasets sines stocks] [--models timegan ttgan] [--iterations N] ...``

Quality of TimeGAN and TTGAN on the TimeGAN benchmarks, next to the published numbers. For each data set
and model: train with ``--iterations`` per phase (windows of 24, TimeGAN's seq_len), sample one synthetic
window per real window, and score with the TimeGAN protocol (discriminative 2000 iterations, predictive
5000 iterations; ``--runs`` repetitions). Prints a table (``--json``: one object) with the training
budget and the wall time of every step, and writes ``results.json`` under ``--out``.

The paper budgets (TimeGAN 50 000, TTGAN 10 000 iterations per phase) take hours to days on a CPU (see
``python -m psg.bench gan``); a reduced budget gives reduced quality, and the output says which it was.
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

from psg.gan.data import WindowSet, load_windows
from psg.gan.evaluate import evaluate, prepare
from psg.gan.generate import load_run
from psg.gan.train import make_config, train

# (discriminative, predictive), lower is better; TimeGAN paper (NeurIPS 2019, Table 2) and Diffusion-TS (ICLR 2024).
PUBLISHED = {
    "sines": {"TimeGAN paper": (0.011, 0.093), "Diffusion-TS": (0.006, 0.093)},
    "stocks": {"TimeGAN paper": (0.102, 0.038), "Diffusion-TS": (0.067, 0.036), "real data (pred)": (None, 0.036)},
}
PRESET = {"timegan": "timegan-paper", "ttgan": "ttgan-paper"}


def run_one(dataset: str, model: str, a: argparse.Namespace, out: Path) -> dict[str, Any]:
    real = load_windows(dataset, 24, seed=a.seed)
    model_args = {}
    if model == "ttgan":
        model_args = dict(d_model=a.d_model, n_blocks=a.n_blocks, n_heads=a.n_heads, d_ff=a.d_ff)
    run_dir = out / f"{dataset}-{model}"
    shutil.rmtree(run_dir, ignore_errors=True)
    cfg = make_config(model, PRESET[model], data=dataset, out=str(run_dir), seq_len=24, batch_size=a.batch_size,
                      iterations=a.iterations, seed=a.seed, threads=a.threads, checkpoint_every=0, log_every=50, device=a.device,
                      model_args=model_args)
    t0 = time.perf_counter()
    train(cfg, data=real, progress=False)
    train_s = time.perf_counter() - t0
    gen = load_run(run_dir, a.device)
    synthetic = WindowSet(gen.sample_labelled(len(real.windows), seed=a.seed)[0], real.feature_names, source="generated")
    r, s = prepare(real, synthetic, "auto", a.seed)
    t1 = time.perf_counter()
    scores = evaluate(r, s, runs=a.runs, seed=a.seed, disc_iterations=a.disc_iterations,
                      pred_iterations=a.pred_iterations)
    return {"dataset": dataset, "model": model, "preset": cfg.preset, "iterations_per_phase": a.iterations,
            "batch_size": a.batch_size, "model_config": gen.config["model_config"], "train_s": train_s,
            "metrics_s": time.perf_counter() - t1, **{k: scores[k] for k in ("discriminative", "predictive",
                                                                              "marginal", "autocorrelation",
                                                                              "correlation", "protocol", "runs")}}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m psg.bench gan_quality", description=__doc__.split("\n\n")[1])
    p.add_argument("--datasets", nargs="+", default=["sines", "stocks"], choices=("sines", "stocks"))
    p.add_argument("--models", nargs="+", default=["timegan", "ttgan"], choices=("timegan", "ttgan"))
    p.add_argument("--iterations", type=int, default=100, help="per phase (paper: 50000 TimeGAN, 10000 TTGAN)")
    p.add_argument("--batch-size", type=int, default=128)
    p.add_argument("--d-model", type=int, default=256, help="TTGAN width (paper 256)")
    p.add_argument("--n-blocks", type=int, default=3, help="TTGAN blocks (paper 3)")
    p.add_argument("--n-heads", type=int, default=8, help="TTGAN heads (paper 8)")
    p.add_argument("--d-ff", type=int, default=512, help="TTGAN feed-forward width (paper 512)")
    p.add_argument("--runs", type=int, default=2, help="metric repetitions (papers: 10 TimeGAN, 5 Diffusion-TS)")
    p.add_argument("--disc-iterations", type=int, default=2000)
    p.add_argument("--pred-iterations", type=int, default=5000)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--device", default="cpu", help="training and sampling device (the metrics run on the CPU)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("runs/gan_quality"))
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    t0 = time.perf_counter()
    rows = [run_one(d, m, a, a.out) for d in a.datasets for m in a.models]
    res = {"rows": rows, "published": PUBLISHED, "wall_s": time.perf_counter() - t0, "threads": a.threads,
           "command": "python -m psg.bench gan_quality " + " ".join(argv if argv is not None else sys.argv[1:])}
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "results.json").write_text(json.dumps(res, indent=2) + "\n")
    if a.json:
        print(json.dumps(res))
        return 0
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"TimeGAN protocol, {a.runs} runs (mean ± std); total {res['wall_s'] / 60:.1f} min")
    for col in ("data", "model", "budget", "train", "disc", "pred"):
        t.add_column(col)
    for r in rows:
        t.add_row(r["dataset"], r["model"], f"{r['iterations_per_phase']} it/phase x B{r['batch_size']}",
                  f"{r['train_s']:.0f} s", f"{r['discriminative']['mean']:.3f} ± {r['discriminative']['std']:.3f}",
                  f"{r['predictive']['mean']:.3f} ± {r['predictive']['std']:.3f}")
    for d in a.datasets:
        for who, (disc, pred) in PUBLISHED[d].items():
            t.add_row(d, who, "published", "", "" if disc is None else f"{disc:.3f}", f"{pred:.3f}")
    Console().print(t)
    return 0


if __name__ == "__main__":
    sys.exit(main())
