"""Sim-to-real check of a fitted plant: an inference model trained on the re-emulated data and
one trained on the recording, both tested on the recording's same held-out split.

    python scripts/fit_validation.py RECORDING PLANT.TOML [--epochs 8]

RECORDING must be one the fitter did not see (another seed). Per episode: the first 70 %
trains, the last 30 % tests. Prints the force and marker NRMSE of both and their ratio.
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def main() -> None:
    import psg.dataset as D
    from psg.experiment.inference import InferenceTrainConfig, predict, train_inference
    from psg.metrics.nrmse import nrmse
    from psg.sim.fit import read_recording
    from psg.sim.fit.emulate import reemulate
    from psg.sim.fit.plant import infer_robot
    from psg.sim.fit.regulator import RegulatorModel

    p = argparse.ArgumentParser()
    p.add_argument("recording")
    p.add_argument("plant")
    p.add_argument("--epochs", type=int, default=8)
    p.add_argument("--window", type=int, default=50)
    a = p.parse_args()
    rec = read_recording(a.recording)
    robot = infer_robot(rec)
    regs = [RegulatorModel(0.2, 0.03, 1.0, 0.0, 250.0, 1 / rec.fps) for _ in range(rec.n_channels)]
    sim = reemulate(rec, a.plant, robot, regs, seed=5000)
    ds = D.load(a.recording)
    inputs = ds.columns(ds.groups["inputs"])
    targets = {k: ds.columns(v) for k, v in ds.groups["targets"].items()}

    def windows(arrs: list[np.ndarray], part: str) -> np.ndarray:
        out = []
        for x in arrs:
            cut = int(0.7 * len(x))
            seg = x[:cut] if part == "train" else x[cut:]
            w = D.windows(seg, length=a.window, stride=1 if part == "test" else 2)
            out.append(w[np.isfinite(w[:, :, inputs]).all(axis=(1, 2))])
        return np.concatenate(out)

    real = [e.data for e in rec.episodes]
    test = windows(real, "test")
    scores = {}
    for name, train_arrs in (("trained on the recording", real), ("trained on the re-emulation", sim)):
        train = windows(train_arrs, "train")
        scaler = D.MinMaxScaler().fit(train)
        cfg = InferenceTrainConfig(preset="quick", max_epochs=a.epochs, batches_per_epoch=60, patience=4, threads=1)
        res = train_inference(scaler.transform(train), inputs, targets, cfg)
        zt = scaler.transform(test)
        pred = predict(res.model, zt[:, :, inputs])
        full = zt.copy()
        flat = [c for cols in targets.values() for c in cols]
        full[:, :, flat] = pred
        back = scaler.inverse_transform(full)
        scores[name] = {g: nrmse(back[:, :, cols], test[:, :, cols]) for g, cols in targets.items()}
    ratio = {g: scores["trained on the re-emulation"][g] / scores["trained on the recording"][g] for g in targets}
    print(json.dumps({"nrmse_percent": scores, "sim_to_real_ratio": ratio, "test_windows": len(test)}, indent=1))


if __name__ == "__main__":
    main()
