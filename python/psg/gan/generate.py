"""Sample a trained model: synthetic windows in physical units, written as a data set or an array.

    python -m psg.generate RUN_DIR --n N [--label L] [--seed S] [--device cpu|cuda] [--late on|off] --out OUT

``OUT`` is a new directory (a ``psg.dataset`` data set, one episode per window, all windows packed into
one Parquet file, each episode's meta holding its label and the generator; readable by ``psg.dataset.load``
next to real data, and shown by ``python -m psg.dataset info``), or ``FILE.npy`` (the (n, T, F) array).
"""

from __future__ import annotations

import argparse
import itertools
import sys
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch

from psg import PsgError
from psg.dataset import MinMaxScaler, write_dataset
from psg.gan import best_of, checkpoint
from psg.models import MODELS, TimeGAN
from psg.util.argtypes import positive_int


class LabelError(PsgError, ValueError):
    """A label was asked of a model that has none, or a label the model was not trained on."""


@dataclass
class TrainedGenerator:
    model: TimeGAN  # the network, in eval mode
    scaler: MinMaxScaler  # maps the model's [0, 1] output back to physical units
    data: dict[str, Any]  # the training data's record: feature_names, units, fps, label_names, label_counts...
    config: dict[str, Any]  # the resolved training config

    @property
    def conditional(self) -> bool:
        return self.model.cfg.n_labels > 0

    def label_ids(
        self, n: int, label: str | int | Sequence[str | int] | None, gen: torch.Generator
    ) -> torch.Tensor | None:
        """One class id per window: a name or id for all, one per window, or None (training frequencies)."""
        names = list(self.data["label_names"])
        if not self.conditional:
            if label is not None:
                raise LabelError("this model is unconditional: it takes no --label")
            return None
        if label is None:
            freq = torch.tensor(self.data["label_counts"], dtype=torch.float64)
            return torch.multinomial(freq / freq.sum(), n, replacement=True, generator=gen)
        wanted = [label] * n if isinstance(label, (str, int, np.integer)) else list(label)
        if len(wanted) != n:
            raise LabelError(f"{len(wanted)} labels for {n} windows")
        ids = []
        for w in wanted:
            if isinstance(w, str) and w in names:
                ids.append(names.index(w))
            elif isinstance(w, str) and w.isdigit() and int(w) < len(names):  # "1" from the CLI: an index
                ids.append(int(w))
            elif isinstance(w, (int, np.integer)) and not isinstance(w, bool) and 0 <= int(w) < len(names):
                ids.append(int(w))
            else:
                raise LabelError(f"unknown label {w!r}; the model knows {names}")
        return torch.tensor(ids, dtype=torch.long)

    def sample_labelled(self, n: int, label: Any = None, seed: int = 0) -> tuple[np.ndarray, np.ndarray | None]:
        """(windows (n, T, F) in physical units, class id per window or None)."""
        gen = torch.Generator().manual_seed(seed)
        c = self.label_ids(n, label, gen)
        x = self.model.sample(n, c, generator=gen).cpu().numpy()  # (n, T, F) in [0, 1]
        return self.scaler.inverse_transform(x).astype(np.float32), None if c is None else c.numpy()


@dataclass
class MixedGenerator:
    """Equal parts of several trained generators: window i comes from member i % K.

    What a ``--best-of K --mix`` run samples (:mod:`psg.gan.best_of`): the candidates are the same
    configuration trained from different seeds, and each misses the data in its own way, so their
    mixture can be closer to the data than the best of them (docs/models.md, "Mixing the candidates").
    Member j draws its windows with the sampling seed ``seed + j``.
    """

    members: list[TrainedGenerator]

    def __post_init__(self) -> None:
        if not self.members:
            raise ValueError("a mixture needs at least one generator")
        first = self.members[0].data
        for m in self.members[1:]:
            for key in ("feature_names", "label_names"):
                if list(m.data.get(key) or []) != list(first.get(key) or []):
                    raise checkpoint.CheckpointError(
                        f"the generators to mix differ in {key}: {first.get(key)} and {m.data.get(key)}"
                    )

    @property
    def data(self) -> dict[str, Any]:
        return self.members[0].data

    @property
    def config(self) -> dict[str, Any]:
        return self.members[0].config

    @property
    def conditional(self) -> bool:
        return self.members[0].conditional

    def sample_labelled(self, n: int, label: Any = None, seed: int = 0) -> tuple[np.ndarray, np.ndarray | None]:
        """(windows (n, T, F) in physical units, class id per window or None), members interleaved."""
        k = len(self.members)
        per_window = label is not None and not isinstance(label, (str, int, np.integer))
        wanted = list(label) if per_window else None
        if wanted is not None and len(wanted) != n:
            raise LabelError(f"{len(wanted)} labels for {n} windows")
        parts = [  # a member whose share is empty (n < K) is not asked
            m.sample_labelled(len(range(j, n, k)), wanted[j::k] if wanted is not None else label, seed + j)
            for j, m in enumerate(self.members[: max(1, min(n, k))])
        ]
        windows = np.empty((n, *parts[0][0].shape[1:]), dtype=parts[0][0].dtype)
        ids = None if parts[0][1] is None else np.empty(n, dtype=parts[0][1].dtype)
        for j, (w, c) in enumerate(parts):
            windows[j::k] = w
            if ids is not None:
                ids[j::k] = c
        return windows, ids


Generator = TrainedGenerator | MixedGenerator


def load_run(
    run_dir: Path | str, device: str = "cpu", *, mix: bool | None = None, late: bool | None = None
) -> Generator:
    """The model of a run directory (its best checkpoint when it kept one, else its last) or of one file.

    A best-of directory (``--best-of``, :mod:`psg.gan.best_of`) stands for its chosen run, or with
    ``--mix`` for all its candidates alike (a :class:`MixedGenerator`); ``mix`` overrides the run's own
    choice. A run trained with ``mix_late`` samples its best checkpoint and its late checkpoints alike;
    ``late=False`` takes the best checkpoint alone, ``late=True`` insists on the late ones.
    """
    return load_members([run_dir], device, mix=mix, late=late)


def load_members(
    paths: Sequence[Path | str], device: str = "cpu", *, mix: bool | None = None, late: bool | None = None
) -> Generator:
    """What :func:`load_run` gives for each of ``paths`` (runs, best-of runs or files), sampled alike: one
    :class:`MixedGenerator` whose members are the runs' checkpoints, interleaved run by run."""
    runs = [r for p in paths for r in (best_of.sampled_runs(p, mix) or [Path(p)])]
    return mixture([_load_file(f, device) for f in interleaved([sampled_files(r, late) for r in runs])])


def sampled_files(run: Path, late: bool | None = None) -> list[Path]:
    """The checkpoint files one run directory (or one file) samples: best.pt, or its last checkpoint without
    one; then, unless ``late`` is False, its ``mix_late`` checkpoints."""
    run = Path(run)
    if run.is_file():
        return [run]
    best = run / "checkpoints" / checkpoint.BEST  # written when training tracked a quality score
    lates = [] if late is False else checkpoint.late_files(run)
    if late and not lates:
        raise checkpoint.CheckpointError(f"{run} has no late checkpoints: train it with --mix-late N")
    return [best if best.is_file() else checkpoint.resolve(run), *lates]


def interleaved(groups: list[list[Path]]) -> list[Path]:
    """[[a0, a1], [b0, b1, b2]] -> [a0, b0, a1, b1, b2]: every run's members spread alike over the windows."""
    return [f for rank in itertools.zip_longest(*groups) for f in rank if f is not None]


def late_option(value: str | None) -> bool | None:
    """A ``--late on|off`` command-line value as :func:`load_run`'s ``late`` (None: as the run was trained)."""
    return None if value is None else value == "on"


def mixture(members: list[TrainedGenerator]) -> Generator:
    return members[0] if len(members) == 1 else MixedGenerator(members)


def _load_file(path: Path, device: str) -> TrainedGenerator:
    payload = checkpoint.load(path, map_location=device)
    cfg = payload["config"]
    model_cls, cfg_cls, _ = MODELS[cfg["model"]]
    known = {f.name for f in fields(cfg_cls)}
    model = model_cls(cfg_cls(**{k: v for k, v in cfg["model_config"].items() if k in known}))
    model.load_state_dict({**payload["model"], **payload.get("ema", {})})  # averaged weights where training kept them
    model.to(device).eval()
    return TrainedGenerator(model, MinMaxScaler.from_state_dict(payload["scaler"]), payload["data"], cfg)


def sample(run_or_model: Path | str | Generator, n: int, label: Any = None, seed: int = 0) -> np.ndarray:
    """n synthetic windows (n, T, F) in physical units; ``label`` as in :meth:`TrainedGenerator.label_ids`."""
    gen = run_or_model if isinstance(run_or_model, (TrainedGenerator, MixedGenerator)) else load_run(run_or_model)
    return gen.sample_labelled(n, label, seed)[0]


def default_groups(names: list[str]) -> dict[str, Any]:
    """For data without declared groups: the last feature is the target (as in TimeGAN's predictive score)."""
    if len(names) < 2:
        raise ValueError("a data set needs at least one input and one target feature")
    return {"inputs": names[:-1], "targets": {"all": names[-1:]}}


def write_output(out: Path, gen: Generator, windows: np.ndarray, labels: np.ndarray | None, run_dir: str = "") -> Path:
    if out.suffix == ".npy":
        out.parent.mkdir(parents=True, exist_ok=True)
        np.save(out, windows)
        return out
    d = gen.data
    names = list(d["feature_names"])
    key = d.get("label_key") or "label"
    model = gen.config["model"]
    # "scenario" is what `dataset info` groups by: the generator, and the class it was asked for
    metas = [{"generator": model, "run": run_dir, "scenario": f"synthetic ({model})"} for _ in range(len(windows))]
    if labels is not None:
        for meta, k in zip(metas, labels):
            meta[key] = d["label_names"][int(k)]
            meta["scenario"] = f"synthetic ({model}, {key} {meta[key]})"
    return write_dataset(
        out,
        list(windows),
        names,
        dict(zip(names, d["units"])),
        float(d.get("fps") or 1.0),
        metas,
        source="synthetic",
        groups=d.get("groups") or default_groups(names),
        packed=True,
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m psg.generate", description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir", help="a training run directory, or one checkpoint file")
    p.add_argument("--n", type=positive_int, required=True, help="number of windows (>= 1)")
    p.add_argument("--label", help="CTTGAN: the class to generate (its name, or its index); default: the training mix")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu")
    p.add_argument(
        "--late",
        choices=("on", "off"),
        help="a run trained with --mix-late: sample its late checkpoints with the best one (on) or the best "
        "alone (off); default: as trained",
    )
    p.add_argument("--out", required=True, help="a new data-set directory, or FILE.npy")
    a = p.parse_args(argv)
    out = Path(a.out)
    if out.suffix != ".npy" and out.exists() and (not out.is_dir() or any(out.iterdir())):
        p.error(f"--out {out}: exists and is not an empty directory; choose a new one")  # before the model loads
    if out.suffix == ".npy" and out.exists():
        p.error(f"--out {out}: exists; choose a new file")
    try:
        gen = load_run(a.run_dir, a.device, late=late_option(a.late))
        windows, labels = gen.sample_labelled(a.n, a.label, a.seed)
        out = write_output(out, gen, windows, labels, str(a.run_dir))
    except (checkpoint.CheckpointError, LabelError, ValueError, FileExistsError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
