"""``python -m psg.train``: the command line over :mod:`psg.gan.train` (one run) and
:mod:`psg.gan.best_of` (``--best-of K`` seeds side by side), which is why it is a module of its own."""

from __future__ import annotations

import argparse
import os
import sys

from psg.gan import best_of, checkpoint
from psg.gan import train as T
from psg.gan.data import DataError
from psg.gan.train import PRESETS, TrainingInterrupted, make_config, resume, train
from psg.models import MODELS


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m psg.train",
        description=(T.__doc__ or "").split("\n\n")[0],
        usage="%(prog)s MODEL --data DATA --out RUN_DIR [options]\n       %(prog)s --resume RUN_DIR [options]",
    )
    p.add_argument("model", nargs="?", choices=sorted(MODELS), help="which model to train")
    p.add_argument("--data", help="sines, stocks, FILE.csv, FILE.npy or a psg data-set directory")
    p.add_argument("--preset", choices=sorted(PRESETS), help="defaults: timegan-paper for timegan, else ttgan-paper")
    p.add_argument("--out", metavar="RUN_DIR", help="where the run goes (required, except with --resume)")
    p.add_argument("--resume", metavar="RUN_DIR", help="continue this run from its last checkpoint")
    p.add_argument("--iterations", type=int, help="iterations per phase (the most, with a budget or early stop)")
    p.add_argument(
        "--budget-minutes",
        type=float,
        help="train to the best quality reachable in this wall time "
        "(holds out 10%% of the windows and keeps checkpoints/best.pt)",
    )
    p.add_argument("--batch-size", type=int)
    p.add_argument("--seq-len", type=int)
    p.add_argument("--lr", type=float)
    p.add_argument("--joint-lr", type=float, help="learning rate of the joint phase alone (default: --lr)")
    p.add_argument(
        "--joint-lr-decay",
        type=float,
        help="the joint lr falls linearly to 0 over this last share of the joint phase's time (0: constant)",
    )
    p.add_argument(
        "--ema-decay",
        type=float,
        help="sample from an average of the generator's weights with this decay (0: off; psg.gan.ema)",
    )
    p.add_argument(
        "--mix-late",
        type=int,
        metavar="N",
        help="also keep N checkpoints spread over the joint phase's last 30%% and sample them alike with the "
        "best one (0: the best alone)",
    )
    p.add_argument("--cell", choices=("gru", "lstm"), help="recurrent cell (default gru)")
    p.add_argument("--label-key", help="CTTGAN: episode meta key or CSV column with the class (e.g. behaviour)")
    p.add_argument("--device", help="cpu or cuda")
    p.add_argument("--seed", type=int)
    p.add_argument("--checkpoint-every", type=int, help="steps between checkpoints (0: only at the end)")
    p.add_argument("--log-every", type=int, help="steps between losses.csv rows")
    p.add_argument("--threads", type=int, help="torch CPU threads")
    p.add_argument("--stop-at", type=int, help="pause (with a checkpoint) at this global step")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument(
        "--best-of",
        type=int,
        metavar="K",
        help="train seeds SEED..SEED+K-1 side by side (threads split between them) and keep the run with the "
        "best quality score (needs a held-out split: the cpu preset; psg.gan.best_of)",
    )
    p.add_argument(
        "--mix",
        action="store_true",
        help="with --best-of: sample every candidate alike (window i from candidate i %% K) instead of the best one",
    )
    a = p.parse_args(argv)
    if a.mix and not a.best_of:
        p.error("--mix mixes the candidates of --best-of K: give --best-of")
    progress = False if a.no_progress else None
    try:
        if a.resume and best_of.read_record(a.resume) is not None:
            if a.stop_at is not None or a.device:
                p.error("--resume of a best-of run takes no --stop-at or --device")
            out = best_of.resume_best_of(a.resume, progress=progress)
        elif a.resume:
            out = resume(a.resume, stop_at=a.stop_at, progress=progress, device=a.device)
        else:
            if not (a.model and a.data and a.out):
                p.error("give MODEL, --data and --out (or --resume RUN_DIR)")
            cfg = make_config(
                a.model,
                a.preset,
                data=a.data,
                out=a.out,
                iterations=a.iterations,
                batch_size=a.batch_size,
                seq_len=a.seq_len,
                lr=a.lr,
                joint_lr=a.joint_lr,
                ema_decay=a.ema_decay,
                mix_late=a.mix_late,
                joint_lr_decay=a.joint_lr_decay,
                label_key=a.label_key,
                device=a.device,
                seed=a.seed,
                checkpoint_every=a.checkpoint_every,
                log_every=a.log_every,
                threads=a.threads,
                budget_minutes=a.budget_minutes,
                model_args={"cell": a.cell} if a.cell else None,
            )
            if a.best_of and a.stop_at is not None:
                p.error("--best-of takes no --stop-at")
            out = (
                best_of.train_best_of(cfg, a.best_of, mix=a.mix, progress=progress)
                if a.best_of
                else train(cfg, stop_at=a.stop_at, progress=progress)
            )
    except (DataError, checkpoint.CheckpointError, FileExistsError, ValueError, best_of.CandidateFailed) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except TrainingInterrupted as stop:
        if int(os.environ.get("RANK", "0")) == 0:
            saved = f"checkpoint {stop.checkpoint_path}" if stop.checkpoint_path else "each candidate's checkpoint"
            print(
                f"psg.train: {stop}; {saved} saved. Resume with: python -m psg.train --resume {stop.run_dir}",
                file=sys.stderr,
            )
        return stop.exit_code
    except KeyboardInterrupt:  # before the first step (loading data), or a second Ctrl-C
        print("psg.train: interrupted before a step could be saved; nothing new was checkpointed", file=sys.stderr)
        return 130
    if int(os.environ.get("RANK", "0")) == 0:
        print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
