"""PNG figures of recorded against re-emulated signals: per episode, the inputs and a target
of each group over time (matplotlib, no display)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .recording import Recording


def write_figures(rec: Recording, emulated: list[np.ndarray], out_dir: Path, max_samples: int = 1500) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    names = [rec.pressure_names[0], rec.flex_names[0]]
    if rec.force_names:
        names.append(rec.force_names[-1])
    if rec.marker_names:
        names.extend(rec.marker_names[0][-1])  # the first finger's tip marker
    cols = [rec.feature_names.index(n) for n in names]
    paths = []
    for k, (e, sim) in enumerate(zip(rec.episodes, emulated)):
        n = min(len(e.data), max_samples)
        t = np.arange(n) / rec.fps
        fig, axes = plt.subplots(len(cols), 1, figsize=(10, 1.8 * len(cols)), sharex=True)
        for ax, name, c in zip(np.atleast_1d(axes), names, cols):
            ax.plot(t, e.data[:n, c], lw=0.8, label="recorded")
            ax.plot(t, sim[:n, c], lw=0.8, alpha=0.8, label="re-emulated")
            ax.set_ylabel(name, fontsize=8)
        np.atleast_1d(axes)[0].legend(loc="upper right", fontsize=8)
        np.atleast_1d(axes)[-1].set_xlabel("time, s")
        fig.suptitle(f"episode {k} ({e.scenario or e.behaviour}): recorded vs re-emulated", fontsize=10)
        fig.tight_layout()
        path = out_dir / f"episode_{k:03d}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    return paths
