"""A small single-finger-shaped (PSF) data set with learnable physics, for the experiment tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from psg.dataset import write_dataset

NAMES = ["pressure", "flex", "force_x", "force_y", "m1_x", "m1_y", "m2_x", "m2_y"]
UNITS = {
    "pressure": "kPa",
    "flex": "V",
    "force_x": "N",
    "force_y": "N",
    "m1_x": "mm",
    "m1_y": "mm",
    "m2_x": "mm",
    "m2_y": "mm",
}
GROUPS = {
    "inputs": ["pressure", "flex"],
    "targets": {"force": ["force_x", "force_y"], "markers": ["m1_x", "m1_y", "m2_x", "m2_y"]},
    "labels": ["scenario", "behaviour"],
}


def finger_episode(rng: np.random.Generator, n: int, oscillating: bool, contact: bool) -> np.ndarray:
    t = np.arange(n) / 10.0
    if oscillating:
        p = 40 + 35 * np.sin(2 * np.pi * 0.2 * t + rng.uniform(0, 6))
    else:
        p = np.clip(np.cumsum(rng.normal(0, 3, n)) + 40, 0, 80)
    bend = p / 80.0
    flex = 1.0 + 0.8 * bend + rng.normal(0, 0.01, n)
    k = 1.5 if contact else 0.0  # free bending: nothing presses the load cell, its reading is noise (as the emulator's)
    force = np.stack([k * bend, 0.5 * k * bend**2], axis=1) + rng.normal(0, 0.01, (n, 2))
    ang = 1.2 * bend * (0.6 if contact else 1.0)
    m1 = np.stack([30 * np.sin(ang), 30 * np.cos(ang)], axis=1)
    m2 = np.stack([60 * np.sin(ang), 60 * np.cos(ang)], axis=1)
    return np.column_stack([p, flex, force, m1, m2])


# Gaps written into every episode by write_finger_dataset(gaps=True): (row, column) set to NaN.
MARKER_GAP = (slice(40, 43), 5)  # an occluded marker coordinate (m1_y) for 3 steps: a masked target
INPUT_GAP = (slice(100, 101), 1)  # one missing flex sample (test part): the windows holding it are dropped
FORCE_GAP = (slice(110, 112), 2)  # a stale load cell (force_x) for 2 steps in the test part: masked in NRMSE


def write_finger_dataset(
    root: Path, samples: int = 120, seed: int = 0, labelled: bool = True, gaps: bool = False
) -> Path:
    rng = np.random.default_rng(seed)
    episodes, metas = [], []
    for scenario, osc, contact in (
        ("osc_tip", True, True),
        ("osc_free", True, False),
        ("rand_tip", False, True),
        ("rand_free", False, False),
    ):
        ep = finger_episode(rng, samples, osc, contact)
        if gaps:
            ep[MARKER_GAP] = np.nan
            ep[INPUT_GAP] = np.nan
            ep[FORCE_GAP] = np.nan
        episodes.append(ep)
        metas.append({"scenario": scenario, "behaviour": "tip" if contact else "free"} if labelled else {})
    groups = GROUPS if labelled else {k: v for k, v in GROUPS.items() if k != "labels"}
    return write_dataset(root, episodes, NAMES, UNITS, 10.0, metas, source="import", groups=groups)
