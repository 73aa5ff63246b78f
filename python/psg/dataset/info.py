"""``info``: a summary of a dataset (episodes per scenario, samples, duration, counters), and whether it
needs ``check`` or ``recover``: a journal left by a crash, a data file missing, changed or unreadable."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from . import files

# Per-episode counters summed per scenario. Duplicated and reordered frames are not drops
# (docs/protocol.md, "Sequence numbers"); episodes recorded before they were counted read 0.
COUNTERS = ("drops", "overruns", "crc_errors", "duplicate_frames", "reordered_frames")


def health(root: Path, index: list[dict[str, Any]]) -> list[str]:
    """What is wrong with the data files, found without reading their rows: each one's checksum and
    Parquet footer (row count) against meta/episodes.jsonl, and files the index does not list.
    ``check`` reports the details; an empty list means nothing is known to be wrong."""
    out: list[str] = []
    seen: dict[str, int] = {}  # file -> rows its episodes claim (several episodes when packed)
    sums: dict[str, set[str]] = {}  # file -> the checksums the index gives it
    for e in index:
        seen[str(e["file"])] = seen.get(str(e["file"]), 0) + int(e["sample_count"])
        sums.setdefault(str(e["file"]), set()).add(str(e["sha256"]))
    for rel, rows in seen.items():
        path = root / rel
        if not path.is_file():
            out.append(f"{rel}: missing")
            continue
        if sums[rel] != {files.sha256_file(path)}:
            out.append(f"{rel}: sha256 does not match meta/episodes.jsonl (changed or corrupted)")
            continue
        try:
            n = pq.read_metadata(path).num_rows
        except (OSError, pa.ArrowException) as err:
            out.append(f"{rel}: unreadable Parquet ({err})")
            continue
        if n != rows:
            out.append(f"{rel}: {n} rows, but meta/episodes.jsonl says {rows}")
    data = root / "data"
    for p in sorted(data.glob("*.parquet")) if data.is_dir() else []:
        if f"data/{p.name}" not in seen:
            out.append(f"data/{p.name}: not in meta/episodes.jsonl (an interrupted join)")
    return out


def summary(root: str | Path) -> dict[str, Any]:
    """The facts ``python -m psg.dataset info`` prints: the metadata files, and each data file's
    checksum and footer (so a broken dataset never looks normal)."""
    root = Path(root)
    info = files.read_info(root)
    index = files.read_index(root)
    fps = float(info["fps"])
    groups = info.get("groups") or {}
    per: dict[str, dict[str, Any]] = {}
    for e in index:
        s = per.setdefault(
            str(e.get("scenario")), {"episodes": 0, "samples": 0, "incomplete": 0, **dict.fromkeys(COUNTERS, 0)}
        )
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
        "problems": health(root, index),
    }


def render(s: dict[str, Any]) -> None:
    from rich.table import Table

    from psg.util.console import console

    con = console()
    if s["unrecovered_journals"] or s["problems"]:
        steps = (
            ["`python -m psg.dataset recover DIR` (a recording crashed: its journal is not an episode yet)"]
            if s["unrecovered_journals"]
            else []
        ) + ["`python -m psg.dataset check DIR` for every problem"]
        con.print(f"[bold red]{s['root']} is NOT in a usable state: run " + ", then ".join(steps) + "[/bold red]")
        for prob in s["problems"]:
            con.print(f"[red]  {prob}[/red]")
    tg = ", ".join(f"{k} {v}" for k, v in s["groups"]["targets"].items())
    con.print(
        f"[bold]{s['root']}[/bold]: {s['episodes']} episodes, {s['samples']} samples "
        f"({s['duration_s']:.1f} s at {s['fps']:g} Hz), {s['incomplete']} incomplete"
    )
    con.print(
        f"features {s['n_features']}: inputs {s['groups']['inputs']}, targets {tg}; labels {s['groups']['labels']}"
    )
    con.print(f"source {s['source']}, calibration {s['calibration_hash']}, {s['psg_version']}")
    t = Table("scenario", "episodes", "samples", "incomplete", "drops", "overruns", "CRC errors")
    for name, v in s["per_scenario"].items():
        t.add_row(name, *(str(v[k]) for k in ("episodes", "samples", "incomplete", "drops", "overruns", "crc_errors")))
    con.print(t)
    dup = sum(v["duplicate_frames"] for v in s["per_scenario"].values())
    late = sum(v["reordered_frames"] for v in s["per_scenario"].values())
    con.print(f"frames that arrived twice: {dup}, out of order: {late} (not drops: their data arrived)")
    if s["unrecovered_journals"]:
        con.print(
            f"[yellow]unrecovered journals: {s['unrecovered_journals']} (run `python -m psg.dataset recover`)[/yellow]"
        )
