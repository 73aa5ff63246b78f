"""``python -m psg.dataset recover|check|info|export DIR ...`` and ``import FILE... --map MAP --out DIR``.

Exit codes: 0 success; 1 the dataset has problems (check) or the command failed on the
data; 2 usage error or DIR is not a dataset.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .errors import DatasetError, DatasetFormatError
from .files import info_path

EXIT_OK, EXIT_PROBLEMS, EXIT_USAGE = 0, 1, 2


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m psg.dataset", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("recover", help="turn journals left by a crash into incomplete episodes")
    r.add_argument("dir")
    c = sub.add_parser("check", help="validate schema, frame_index, counts and checksums")
    c.add_argument("dir")
    c.add_argument("--json", action="store_true", help="print the problems as one JSON object")
    i = sub.add_parser("info", help="print a summary")
    i.add_argument("dir")
    i.add_argument("--json", action="store_true")
    e = sub.add_parser("export", help="export as LeRobot v3.0 (sensor-only) or CSV")
    e.add_argument("dir")
    e.add_argument("--format", choices=["lerobot", "csv"], required=True)
    e.add_argument("--out", required=True, help="a new or empty directory")
    e.add_argument("--drop-incomplete", action="store_true", help="lerobot: leave out episodes marked incomplete")
    im = sub.add_parser(
        "import", help="turn external recordings (csv, parquet, npy, npz, mat) into a dataset, per a TOML map"
    )
    im.add_argument("files", nargs="+", metavar="FILE", help="one recording per episode, in this order")
    im.add_argument("--map", required=True, help="the TOML map: features, units, groups, fps, labels (docs/import.md)")
    im.add_argument("--out", required=True, help="a new or empty directory")
    im.add_argument("--dry-run", action="store_true", help="read and map every file, write nothing")
    a = p.parse_args(argv)
    if a.cmd == "import":
        return _import(a)
    if not info_path(Path(a.dir)).is_file():
        print(f"error: {a.dir} is not a psg dataset directory (no meta/info.json)", file=sys.stderr)
        return EXIT_USAGE
    try:
        if a.cmd == "check":
            from .check import check

            problems = check(a.dir)
            if a.json:
                print(json.dumps({"ok": not problems, "problems": [str(x) for x in problems]}))
            else:
                for prob in problems:
                    print(f"error: {prob}", file=sys.stderr)
                if not problems:
                    print(f"{a.dir}: ok")
            return EXIT_PROBLEMS if problems else EXIT_OK
        if a.cmd == "recover":
            from .recover import recover

            done = recover(a.dir)
            for d in done:
                extra = f", discarded {d.discarded_bytes} bytes ({d.problem})" if d.problem else ""
                print(f"episode {d.episode_index}: {d.action}, {d.samples} samples{extra}")
            if not done:
                print(f"{a.dir}: nothing to recover")
            return EXIT_OK
        if a.cmd == "info":
            from .info import render, summary

            s = summary(a.dir)
            print(json.dumps(s)) if a.json else render(s)
            return EXIT_PROBLEMS if s["problems"] or s["unrecovered_journals"] else EXIT_OK
        if a.cmd == "export":
            from .export import export_csv, export_lerobot

            if a.format == "lerobot":
                out = export_lerobot(a.dir, a.out, drop_incomplete=a.drop_incomplete)
            else:
                out = export_csv(a.dir, a.out)
            print(f"exported {a.dir} as {a.format} to {out}")
            return EXIT_OK
    except DatasetFormatError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_PROBLEMS
    except (DatasetError, FileExistsError, ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_PROBLEMS
    return EXIT_USAGE


def _import(a: argparse.Namespace) -> int:
    from .import_ import import_recordings

    try:
        result = import_recordings(a.files, a.map, a.out, dry_run=a.dry_run)
    except (DatasetError, ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_PROBLEMS
    if a.dry_run:
        print(f"would import {result.summary()} (dry run: nothing written)")
    else:
        print(f"imported {result.summary()} into {result.root}")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
