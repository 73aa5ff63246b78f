"""Train TimeGAN, TTGAN or CTTGAN with the TimeGAN protocol (three phases, five Adam optimisers).

    python -m psg.train timegan|ttgan|cttgan --data DIR|sines|stocks|FILE.csv [--preset P]
        [--iterations N] [--device cpu|cuda] [--seed S] --out RUN_DIR
    python -m psg.train --resume RUN_DIR
    torchrun --nproc_per_node 2 -m psg.train ...      # DistributedDataParallel (gloo on CPU, nccl on GPU)

A run directory holds ``config.json``, ``losses.csv`` and ``checkpoints/`` (``step_XXXXXXXX.pt`` every
``checkpoint_every`` steps and at the end, ``last.pt`` pointing at the newest). One *step* is one
iteration of a phase; a run has 3 x ``iterations`` steps: embedding, supervised, joint.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import sys
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Iterator

import torch
import torch.distributed as dist

from psg.gan import checkpoint
from psg.gan.log import LossLog, loss_text, progress_bars
from psg.gan.data import DataError, WindowSet, load_windows
from psg.dataset import MinMaxScaler
from psg.models import MODELS, build_model
from psg.models.threads import torch_threads

PHASES = ("embedding", "supervised", "joint")


@dataclass
class TrainConfig:
    model: str = "ttgan"  # "timegan", "ttgan" or "cttgan"
    data: str = "sines"  # --data: "sines", "stocks", FILE.csv, FILE.npy or a psg data-set directory
    out: str = "runs/gan"  # RUN_DIR: config, losses.csv and checkpoints go here
    preset: str = ""  # name of the preset the values came from (a record; the values below are what counts)
    seq_len: int = 24  # T: window length in steps
    batch_size: int = 128  # windows per mini-batch, per process under torchrun
    iterations: int = 50_000  # iterations of *each* of the three phases
    lr: float = 1e-3  # Adam learning rate of all five optimisers
    betas: tuple[float, float] = (0.9, 0.999)  # Adam betas
    eps: float = 1e-8  # Adam epsilon
    d_threshold: float = 0.15  # the discriminator is stepped only when its loss exceeds this
    seed: int = 0  # seeds weights, data shuffling, batches and noise (process r uses seed + r for batches)
    device: str = "cpu"  # "cpu" or "cuda" (under torchrun each process takes cuda:LOCAL_RANK)
    checkpoint_every: int = 1000  # steps between checkpoints; 0 = only at the end
    keep_checkpoints: int = 3  # how many step_*.pt files to keep
    log_every: int = 10  # steps between rows of losses.csv (the last step of each phase is always logged)
    label_key: str | None = None  # CTTGAN: episode-meta key (or CSV column) giving each window's class
    threads: int = 0  # torch CPU threads; 0 = torch's default
    model_args: dict[str, Any] = field(default_factory=dict)  # model-config overrides (hidden, cell, d_model...)


PRESETS: dict[str, dict[str, Any]] = {
    "timegan-paper": dict(seq_len=24, batch_size=128, iterations=50_000, lr=1e-3, betas=(0.9, 0.999), eps=1e-8),
    "ttgan-paper": dict(seq_len=50, batch_size=256, iterations=10_000, lr=5e-4, betas=(0.9, 0.98), eps=1e-9),
    "tiny": dict(seq_len=8, batch_size=16, iterations=20, lr=1e-3, checkpoint_every=10, log_every=1, threads=1,
                 model_args=dict(hidden=8, d_model=16, n_blocks=1, n_heads=2, d_ff=32)),
}
DEFAULT_PRESET = {"timegan": "timegan-paper", "ttgan": "ttgan-paper", "cttgan": "ttgan-paper"}


def make_config(model: str, preset: str | None = None, **overrides: Any) -> TrainConfig:
    """Preset values, then explicit overrides (None means "not given")."""
    preset = preset or DEFAULT_PRESET.get(model, "timegan-paper")
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; expected one of {sorted(PRESETS)}")
    values = {**PRESETS[preset], **{k: v for k, v in overrides.items() if v is not None}}
    values["model_args"] = {**PRESETS[preset].get("model_args", {}), **(overrides.get("model_args") or {})}
    return TrainConfig(model=model, preset=preset, **values)


class Trainer:
    """The model, its five optimisers and the step schedule; ``step()`` advances one phase iteration."""

    def __init__(self, cfg: TrainConfig, data: WindowSet, scaler: MinMaxScaler | None = None):
        if cfg.model not in MODELS:
            raise ValueError(f"unknown model {cfg.model!r}; expected one of {sorted(MODELS)}")
        if data.windows.shape[1] != cfg.seq_len:
            raise DataError(f"data windows have {data.windows.shape[1]} steps, config seq_len is {cfg.seq_len}")
        conditional = MODELS[cfg.model][2]
        if conditional and data.labels is None:
            raise DataError(f"{cfg.model} needs labelled windows: give --label-key (episode meta key or CSV column)")
        self.cfg, self.data = cfg, data
        self.world = dist.get_world_size() if dist.is_initialized() else 1
        self.rank = dist.get_rank() if dist.is_initialized() else 0
        self.device = torch.device(cfg.device)
        self.scaler = scaler or MinMaxScaler().fit(data.windows, data.feature_names)
        self.x = torch.from_numpy(self.scaler.transform(data.windows).astype('float32')).to(self.device)  # (n, T, F) in [0, 1]
        self.c = torch.from_numpy(data.labels).to(self.device) if conditional else None  # (n,) class ids
        torch.manual_seed(cfg.seed)  # identical initial weights in every process
        n_labels = len(data.label_names) if conditional else 0
        self.model = build_model(cfg.model, n_features=self.x.shape[2], seq_len=cfg.seq_len, n_labels=n_labels,
                                 **cfg.model_args).to(self.device)
        self.net: torch.nn.Module = self.model
        if self.world > 1:  # every step is one forward of the whole model; unused nets are skipped
            self.net = torch.nn.parallel.DistributedDataParallel(self.model, find_unused_parameters=True)
        self.opts = {name: torch.optim.Adam(params, lr=cfg.lr, betas=tuple(cfg.betas), eps=cfg.eps)
                     for name, params in self.model.param_groups().items()}
        self.batches = torch.Generator().manual_seed(cfg.seed + 7919 * self.rank)  # batches and noise
        self.steps_done = 0

    @property
    def total_steps(self) -> int:
        return 3 * self.cfg.iterations

    def where(self, step: int) -> tuple[str, int]:
        """(phase, iteration within the phase) of a 0-based global step."""
        return PHASES[min(step // self.cfg.iterations, 2)], step % self.cfg.iterations

    def batch(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """A fresh random mini-batch of real windows (B, T, F), noise Z ~ U[0, 1) (B, T, F) and labels (B,)."""
        idx = torch.randperm(len(self.x), generator=self.batches)[: self.cfg.batch_size]
        z = torch.rand(len(idx), *self.x.shape[1:], generator=self.batches).to(self.device)
        idx = idx.to(self.device)
        return self.x[idx], z, None if self.c is None else self.c[idx]

    def update(self, name: str, x: torch.Tensor, z: torch.Tensor | None, c: torch.Tensor | None) -> dict[str, float]:
        opt = self.opts[name]
        loss, parts = self.net(name, x, z, c)
        opt.zero_grad(set_to_none=True)
        if self.world > 1:
            loss.backward()  # DDP all-reduces every gradient that this step produced
        else:
            loss.backward(inputs=[p for g in opt.param_groups for p in g["params"]])  # only what this step moves
        opt.step()
        return parts

    def joint_iteration(self) -> dict[str, float]:
        parts: dict[str, float] = {}
        for _ in range(2):  # two generator/embedder updates per discriminator check
            x, z, c = self.batch()
            parts.update(self.update("generator", x, z, c))
            parts.update(self.update("embedder", x, z, c))
        x, z, c = self.batch()
        with torch.no_grad():
            d_loss, _ = self.model("discriminator", x, z, c)
        if self.world > 1:  # every process must take the same branch
            dist.all_reduce(d_loss)
            d_loss /= self.world
        stepped = d_loss.item() > self.cfg.d_threshold
        if stepped:
            self.update("discriminator", x, z, c)
        return {**parts, "d": d_loss.item(), "d_stepped": float(stepped)}

    def step(self) -> tuple[str, int, dict[str, float]]:
        phase, it = self.where(self.steps_done)
        if phase == "embedding":
            parts = self.update("embedding", *self.batch())
        elif phase == "supervised":
            parts = self.update("supervised", *self.batch())
        else:
            parts = self.joint_iteration()
        self.steps_done += 1
        return phase, it, parts

    # --- persistence --------------------------------------------------------------------------
    def resolved_config(self) -> dict[str, Any]:
        return {**asdict(self.cfg), "model_config": asdict(self.model.cfg)}

    def data_record(self) -> dict[str, Any]:
        d = self.data
        counts = [int((d.labels == k).sum()) for k in range(len(d.label_names))] if d.labels is not None else []
        return {"feature_names": list(d.feature_names), "units": list(d.units), "fps": d.fps, "source": d.source,
                "label_key": d.label_key, "label_names": list(d.label_names), "label_counts": counts, "groups": d.groups,
                "n_windows": int(len(d.windows))}

    def save(self, run_dir: Path) -> Path:
        ckdir = run_dir / "checkpoints"
        path = checkpoint.save(ckdir / f"step_{self.steps_done:08d}.pt", step=self.steps_done,
                               config=self.resolved_config(), model=self.model, optimizers=self.opts,
                               batch_generator=self.batches, scaler=self.scaler.state_dict(), data=self.data_record())
        tmp = ckdir / (checkpoint.LAST + ".tmp")
        tmp.unlink(missing_ok=True)
        tmp.symlink_to(path.name)
        os.replace(tmp, ckdir / checkpoint.LAST)
        for old in sorted(ckdir.glob("step_*.pt"))[: -max(1, self.cfg.keep_checkpoints)]:
            old.unlink()
        return path

    def restore(self, payload: dict[str, Any]) -> None:
        self.model.load_state_dict(payload["model"])
        for name, opt in self.opts.items():
            opt.load_state_dict(payload["optimizers"][name])
        checkpoint.set_rng_state(payload["rng"], self.batches)
        if self.rank:  # other processes continue with their own, step-dependent stream
            self.batches.manual_seed(self.cfg.seed + 7919 * self.rank + payload["step"])
        self.steps_done = int(payload["step"])


def run(trainer: Trainer, run_dir: Path, stop_at: int | None = None, progress: bool | None = None) -> Path:
    """Step the trainer to the end (or to global step ``stop_at``), logging and checkpointing on rank 0."""
    cfg, lead = trainer.cfg, trainer.rank == 0
    end = trainer.total_steps if stop_at is None else min(stop_at, trainer.total_steps)
    if progress is None:
        progress = lead and sys.stderr.isatty()
    log = LossLog(run_dir, trainer.steps_done) if lead else None
    start_step, t0, saved_at = trainer.steps_done, time.perf_counter(), -1
    with progress_bars(bool(progress and lead)) as bars:
        tasks = {p: bars.add_task(p, total=cfg.iterations, losses="",
                                  completed=min(max(trainer.steps_done - i * cfg.iterations, 0), cfg.iterations))
                 for i, p in enumerate(PHASES)}
        while trainer.steps_done < end:
            phase, it, parts = trainer.step()
            s = trainer.steps_done
            bars.update(tasks[phase], advance=1, losses=loss_text(parts))
            if log is not None and (s % max(1, cfg.log_every) == 0 or it == cfg.iterations - 1):
                log.write(s, phase, it, parts)
            if lead and cfg.checkpoint_every and s % cfg.checkpoint_every == 0:
                trainer.save(run_dir)
                saved_at = s
    wall = time.perf_counter() - t0
    if lead and saved_at != trainer.steps_done:
        trainer.save(run_dir)
    in_sync = replicas_in_sync(trainer.model) if trainer.world > 1 else True
    if log is not None:
        log.close()
        summary = {"steps_done": trainer.steps_done, "total_steps": trainer.total_steps, "finished":
                   trainer.steps_done >= trainer.total_steps, "world_size": trainer.world, "replicas_in_sync": in_sync,
                   "wall_s_this_call": wall, "steps_per_s": (trainer.steps_done - start_step) / max(wall, 1e-9),
                   "device": str(trainer.device), "torch": torch.__version__}
        (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return run_dir


class TrainingInterrupted(Exception):
    """SIGINT or SIGTERM stopped training between two steps; a checkpoint of that step was saved."""

    def __init__(self, signum: int, run_dir: Path, step: int, total: int, checkpoint_path: Path | None):
        self.signum, self.run_dir, self.step, self.total, self.checkpoint_path = signum, run_dir, step, total, checkpoint_path
        super().__init__(f"stopped by {signal.Signals(signum).name} at step {step}/{total}")

    @property
    def exit_code(self) -> int:
        return 128 + self.signum  # 130 for SIGINT, 143 for SIGTERM, as a shell reports it


def run_interruptibly(trainer: Trainer, run_dir: Path, stop_at: int | None = None,
                      progress: bool | None = None) -> Path:
    """:func:`run`, but SIGINT/SIGTERM end it cleanly: the step under way finishes, a checkpoint of it
    is saved (rank 0), and :class:`TrainingInterrupted` says how to resume. A second signal aborts at once.
    Signal handlers can only be set in the main thread; elsewhere this is plain :func:`run`."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return run(trainer, run_dir, stop_at, progress)
    pending: list[int] = []

    def request(signum: int, _frame: Any) -> None:
        if pending:  # asked twice: do not wait for the step
            raise KeyboardInterrupt
        pending.append(signum)

    step = trainer.step

    def step_then_check() -> tuple[str, int, dict[str, float]]:
        out = step()
        if pending:  # between two steps: weights, optimisers and RNGs all belong to steps_done
            raise TrainingInterrupted(pending[0], run_dir, trainer.steps_done, trainer.total_steps, None)
        return out

    previous = {s: signal.signal(s, request) for s in (signal.SIGINT, signal.SIGTERM)}
    trainer.step = step_then_check  # type: ignore[method-assign]
    try:
        return run(trainer, run_dir, stop_at, progress)
    except TrainingInterrupted as stop:
        stop.checkpoint_path = trainer.save(run_dir) if trainer.rank == 0 else None
        raise
    finally:
        trainer.step = step  # type: ignore[method-assign]
        for s, h in previous.items():
            signal.signal(s, h)


def replicas_in_sync(model: torch.nn.Module) -> bool:
    """True when every process holds bit-identical weights (what DDP must guarantee)."""
    flat = torch.cat([p.detach().flatten() for p in model.parameters()])
    hi, lo = flat.clone(), flat.clone()
    dist.all_reduce(hi, op=dist.ReduceOp.MAX)
    dist.all_reduce(lo, op=dist.ReduceOp.MIN)
    return bool(torch.equal(hi, lo))


@contextlib.contextmanager
def _process_group(cfg: TrainConfig) -> Iterator[None]:
    """The process group when launched by torchrun, destroyed at the end if we created it."""
    if "WORLD_SIZE" not in os.environ or dist.is_initialized():  # torchrun sets it, also for one process
        yield
        return
    if cfg.device.startswith("cuda"):
        cfg.device = f"cuda:{int(os.environ.get('LOCAL_RANK', '0'))}"
        torch.cuda.set_device(torch.device(cfg.device))
    dist.init_process_group("nccl" if cfg.device.startswith("cuda") else "gloo")
    try:
        yield
    finally:
        dist.destroy_process_group()


def train(cfg: TrainConfig, *, data: WindowSet | None = None, stop_at: int | None = None,
          progress: bool | None = None) -> Path:
    """Train from scratch into ``cfg.out``; returns the run directory. ``stop_at`` pauses at a global step."""
    run_dir = Path(cfg.out)
    if (run_dir / "checkpoints" / checkpoint.LAST).exists():
        raise FileExistsError(f"{run_dir} already holds a run: use --resume {run_dir} or another --out")
    with torch_threads(cfg.threads), _process_group(cfg):  # the caller's thread count comes back
        data = data or load_windows(cfg.data, cfg.seq_len, label_key=cfg.label_key, seed=cfg.seed)
        trainer = Trainer(cfg, data)
        if trainer.rank == 0:
            run_dir.mkdir(parents=True, exist_ok=True)
            (run_dir / "config.json").write_text(json.dumps(trainer.resolved_config(), indent=2) + "\n")
        return run_interruptibly(trainer, run_dir, stop_at, progress)


def config_from_checkpoint(payload: dict[str, Any]) -> TrainConfig:
    known = {f.name for f in fields(TrainConfig)}
    values = {k: v for k, v in payload["config"].items() if k in known}
    values["betas"] = tuple(values["betas"])
    return TrainConfig(**values)


def resume(run_dir: Path | str, *, data: WindowSet | None = None, stop_at: int | None = None,
           progress: bool | None = None, device: str | None = None) -> Path:
    """Continue a run exactly where its last checkpoint stopped (same batches, noise and optimiser state)."""
    run_dir = Path(run_dir)
    payload = checkpoint.load(run_dir)
    cfg = config_from_checkpoint(payload)
    cfg.out = str(run_dir)
    if device:
        cfg.device = device
    with torch_threads(cfg.threads), _process_group(cfg):
        data = data or load_windows(cfg.data, cfg.seq_len, label_key=cfg.label_key, seed=cfg.seed)
        rec = payload["data"]
        if data.windows.shape[2] != len(rec["feature_names"]) or len(data.windows) != rec["n_windows"]:
            raise DataError(f"the data of {run_dir} changed: {len(data.windows)} windows x {data.windows.shape[2]} "
                            f"features now, {rec['n_windows']} x {len(rec['feature_names'])} when training started")
        trainer = Trainer(cfg, data, MinMaxScaler.from_state_dict(payload["scaler"]))
        trainer.restore(payload)
        return run_interruptibly(trainer, run_dir, stop_at, progress)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m psg.train", description=__doc__.split("\n\n")[0],
                                usage="%(prog)s MODEL --data DATA --out RUN_DIR [options]\n"
                                      "       %(prog)s --resume RUN_DIR [options]")
    p.add_argument("model", nargs="?", choices=sorted(MODELS), help="which model to train")
    p.add_argument("--data", help="sines, stocks, FILE.csv, FILE.npy or a psg data-set directory")
    p.add_argument("--preset", choices=sorted(PRESETS), help="defaults: timegan-paper for timegan, else ttgan-paper")
    p.add_argument("--out", metavar="RUN_DIR", help="where the run goes (required, except with --resume)")
    p.add_argument("--resume", metavar="RUN_DIR", help="continue this run from its last checkpoint")
    p.add_argument("--iterations", type=int, help="iterations per phase")
    p.add_argument("--batch-size", type=int)
    p.add_argument("--seq-len", type=int)
    p.add_argument("--lr", type=float)
    p.add_argument("--cell", choices=("gru", "lstm"), help="recurrent cell (default gru)")
    p.add_argument("--label-key", help="CTTGAN: episode meta key or CSV column with the class (e.g. behaviour)")
    p.add_argument("--device", help="cpu or cuda")
    p.add_argument("--seed", type=int)
    p.add_argument("--checkpoint-every", type=int, help="steps between checkpoints (0: only at the end)")
    p.add_argument("--log-every", type=int, help="steps between losses.csv rows")
    p.add_argument("--threads", type=int, help="torch CPU threads")
    p.add_argument("--stop-at", type=int, help="pause (with a checkpoint) at this global step")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    a = p.parse_args(argv)
    progress = False if a.no_progress else None
    try:
        if a.resume:
            out = resume(a.resume, stop_at=a.stop_at, progress=progress, device=a.device)
        else:
            if not (a.model and a.data and a.out):
                p.error("give MODEL, --data and --out (or --resume RUN_DIR)")
            cfg = make_config(a.model, a.preset, data=a.data, out=a.out, iterations=a.iterations,
                              batch_size=a.batch_size, seq_len=a.seq_len, lr=a.lr, label_key=a.label_key,
                              device=a.device, seed=a.seed, checkpoint_every=a.checkpoint_every,
                              log_every=a.log_every, threads=a.threads,
                              model_args={"cell": a.cell} if a.cell else None)
            out = train(cfg, stop_at=a.stop_at, progress=progress)
    except (DataError, checkpoint.CheckpointError, FileExistsError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except TrainingInterrupted as stop:
        if int(os.environ.get("RANK", "0")) == 0:
            print(f"psg.train: {stop}; checkpoint {stop.checkpoint_path} saved. "
                  f"Resume with: python -m psg.train --resume {stop.run_dir}", file=sys.stderr)
        return stop.exit_code
    except KeyboardInterrupt:  # before the first step (loading data), or a second Ctrl-C
        print("psg.train: interrupted before a step could be saved; nothing new was checkpointed", file=sys.stderr)
        return 130
    if int(os.environ.get("RANK", "0")) == 0:
        print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
