"""Noise, offset and dropout of the load cell and the mocap, from free-bending episodes (the
force is then the load cell at rest, and the markers move only with the pressure)."""

from __future__ import annotations

import numpy as np

from .estimate import Estimate, noise_std
from .recording import Recording


def _nan_runs(col: np.ndarray) -> list[int]:
    """Lengths of the runs of NaN in one column."""
    m = np.concatenate([[0], np.isnan(col).astype(int), [0]])
    d = np.diff(m)
    return list(np.flatnonzero(d == -1) - np.flatnonzero(d == 1))


def identify(rec: Recording, defaults: dict) -> list[Estimate]:
    lc, mo = defaults["load_cell"], defaults["mocap"]
    free = rec.of("free") or rec.episodes
    out: list[Estimate] = []
    if rec.force_names:
        f = np.concatenate([e.force for e in free])
        sig = float(np.nanmedian([noise_std(f[:, k]) for k in range(f.shape[1])]))
        out.append(Estimate("load_cell.noise_n", sig, True, f"force Δ² MAD over {len(f)} free samples"))
        if all(e.tared for e in free):
            out.append(
                Estimate(
                    "load_cell.offset_n", lc["offset_n"], False, "the recording was tared: the power-up offset is gone"
                )
            )
        else:  # an untared load cell reads its offset at rest (free bending presses on nothing)
            mean = np.nanmedian(f, axis=0)
            if len(rec.force_names) == 1:
                value = [0.0, 0.0, float(mean[0])]  # one column: its magnitude, put on the vertical axis
            else:
                axes = {n[-1]: float(v) for n, v in zip(rec.force_names, mean)}
                value = [axes.get("x", 0.0), axes.get("y", 0.0), axes.get("z", 0.0)]
            out.append(
                Estimate("load_cell.offset_n", value, True, f"force at rest, untared, median of {len(f)} free samples")
            )
    else:
        out.append(Estimate("load_cell.noise_n", lc["noise_n"], False, "no force target"))
    if rec.has_markers:
        m = np.concatenate([e.markers for e in free])  # (T, C, M, A)
        flat = m.reshape(len(m), -1)
        sig = float(np.nanmedian([noise_std(flat[:, k]) for k in range(flat.shape[1])]))
        out.append(
            Estimate(
                "mocap.noise_mm", sig, True, f"marker Δ² MAD over {flat.shape[1]} coordinates, {len(m)} free samples"
            )
        )
        # occlusion: a marker's coordinates go NaN together; its runs give the rate and the mean length
        per_marker = m[..., 0].reshape(len(m), -1)
        runs = [r for k in range(per_marker.shape[1]) for r in _nan_runs(per_marker[:, k])]
        seconds = len(m) / rec.fps * per_marker.shape[1]
        rate = f"{len(runs)} occlusions in {seconds:.0f} marker-seconds"
        out.append(Estimate("mocap.occlusion_rate_hz", len(runs) / seconds, True, rate))
        if len(runs) >= 5:
            out.append(
                Estimate(
                    "mocap.occlusion_mean_s",
                    max(float(np.mean(runs)) / rec.fps - 0.5 / rec.fps, 1e-3),
                    True,
                    f"mean NaN run {np.mean(runs):.2f} samples (less half a sample: an occlusion shows if it spans a tick)",
                )
            )
        else:
            out.append(Estimate("mocap.occlusion_mean_s", mo["occlusion_mean_s"], False, "too few occlusions to time"))
    else:
        out.append(Estimate("mocap.noise_mm", mo["noise_mm"], False, "no marker target"))
    return out
