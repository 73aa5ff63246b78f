"""``info``: a summary of a dataset (episodes per scenario, samples, duration, counters)."""
from __future__ import annotations

from pathlib import Path
from typing import Any

from . import files

# Per-episode counters summed per scenario. Duplicated and reordered frames are not drops
# (docs/protocol.md, "Sequence numbers"); episodes recorded before they were counted read 0.
COUNTERS = ("drops", "overruns", "crc_errors", "duplicate_frames", "reordered_frames")


def summary(root: str | Path) -> dict[str, Any]:
    """The facts ``python -m psg.dataset info`` prints, from the metadata files only (fast)."""
    root = Path(root)
    info = files.read_info(root)
    index = files.read_index(root)
    fps = float(info["fps"])
    groups = info.get("groups") or {}
    per: dict[str, dict[str, Any]] = {}
    for e in index:
        s = per.setdefault(str(e.get("scenario")), {"episodes": 0, "samples": 0, "incomplete": 0, **dict.fromkeys(COUNTERS, 0)})
        s["episodes"] += 1
        s["samples"] += int(e["sample_count"])
        s["incomplete"] += 0 if e.get("complete") else 1
        for k in COUNTERS:
            s[k] += int(e.get(k) or 0)
    total = sum(int(e["sample_count"]) for e in index)
    journals = sorted(p.name for p in (root / "journal").glob("*.psgj")) if (root / "journal").is_dir() else []
    return {
        "root": str(root),
        "fps": fps,
        "n_features": len(info["feature_names"]),
        "groups": {
            "inputs": len(groups.get("inputs", [])),
            "targets": {k: len(v) for k, v in (groups.get("targets") or {}).items()},
            "labels": groups.get("labels", []),
        },
        "episodes": len(index),
        "samples": total,
        "duration_s": total / fps,
        "incomplete": sum(0 if e.get("complete") else 1 for e in index),
        "calibration_hash": info.get("calibration_hash"),
        "source": info.get("source"),
        "psg_version": info.get("psg_version"),
        "per_scenario": per,
        "unrecovered_journals": journals,
    }


def render(s: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    con = Console()
    tg = ", ".join(f"{k} {v}" for k, v in s["groups"]["targets"].items())
    con.print(f"[bold]{s['root']}[/bold]: {s['episodes']} episodes, {s['samples']} samples "
              f"({s['duration_s']:.1f} s at {s['fps']:g} Hz), {s['incomplete']} incomplete")
    con.print(f"features {s['n_features']}: inputs {s['groups']['inputs']}, targets {tg}; labels {s['groups']['labels']}")
    con.print(f"source {s['source']}, calibration {s['calibration_hash']}, {s['psg_version']}")
    t = Table("scenario", "episodes", "samples", "incomplete", "drops", "overruns", "CRC errors")
    for name, v in s["per_scenario"].items():
        t.add_row(name, *(str(v[k]) for k in ("episodes", "samples", "incomplete", "drops", "overruns", "crc_errors")))
    con.print(t)
    dup = sum(v["duplicate_frames"] for v in s["per_scenario"].values())
    late = sum(v["reordered_frames"] for v in s["per_scenario"].values())
    con.print(f"frames that arrived twice: {dup}, out of order: {late} (not drops: their data arrived)")
    if s["unrecovered_journals"]:
        con.print(f"[yellow]unrecovered journals: {s['unrecovered_journals']} (run `python -m psg.dataset recover`)[/yellow]")
