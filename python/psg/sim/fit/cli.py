"""``python -m psg.sim fit DATASET --out plant.toml [--robot psg|psf]``.

Fits the emulator's plant to a recorded or imported data set, writes the config (it loads
with ``python -m psg.sim --config`` and ``psg-collect --emulate --sim-config``), re-emulates
the recording under it, prints the fit report and the per-feature comparison, and writes PNG
figures of recorded against re-emulated signals. Exit codes: 0 fitted; 2 usage, or a data set
that cannot be fitted (no pressure or flex inputs, too short), with one message on stderr.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from psg._native import NativeModuleMissing, needs_native

EXIT_OK, EXIT_USAGE = 0, 2


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m psg.sim fit", description=__doc__.split("\n\n")[1].split("\n")[0])
    p.add_argument("dataset", help="a psg data set (psg-collect, or python -m psg.dataset import)")
    p.add_argument("--out", required=True, help="the config file to write (TOML)")
    p.add_argument("--robot", choices=["psg", "psf"], help="the emulator robot (default: from the channel count)")
    p.add_argument("--figures", help="directory of the PNG figures (default: OUT's name + _figures beside it)")
    p.add_argument("--json", help="also write the report as JSON here")
    p.add_argument("--seed", type=int, default=1000, help="seed of the re-emulation (not the recording's: fresh noise)")
    p.add_argument("--no-compare", action="store_true", help="skip the re-emulation, comparison and figures")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        with needs_native("the plant fitter (python -m psg.sim fit)"):
            import psg._psg_io  # noqa: F401
    except NativeModuleMissing as e:
        print(f"psg.sim fit: {e}", file=sys.stderr)
        return EXIT_USAGE
    from rich.console import Console

    from .compare import compare
    from .config import PlantConfigError, check_loads
    from .emulate import reemulate
    from .figures import write_figures
    from .plant import fit
    from .recording import FitDataError, read_recording
    from .report import as_json, print_comparison, print_estimates

    out = Path(args.out)
    if out.exists() and out.is_dir():
        print(f"psg.sim fit: --out {out} is a directory", file=sys.stderr)
        return EXIT_USAGE
    try:
        rec = read_recording(args.dataset)
        result = fit(rec, args.robot)
    except FitDataError as e:
        print(f"psg.sim fit: {e}", file=sys.stderr)
        return EXIT_USAGE
    # write beside, check it loads as the emulator's config, then rename: never a broken file at OUT
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp.write_text(result.config_text)
    try:
        check_loads(tmp, result.robot)
    except PlantConfigError as e:
        tmp.unlink()
        print(f"psg.sim fit: the fitted config does not load ({e}); nothing written", file=sys.stderr)
        return 1
    tmp.replace(out)
    console = Console(stderr=False, width=200)
    print_estimates(result.estimates, console)
    rows = None
    if not args.no_compare:
        emulated = reemulate(rec, out, result.robot, result.regulators, seed=args.seed)
        rows = compare([e.data for e in rec.episodes], emulated, rec.feature_names)
        print_comparison(rows, console)
        fig_dir = Path(args.figures) if args.figures else out.with_name(out.stem + "_figures")
        paths = write_figures(rec, emulated, fig_dir)
        console.print(f"figures: {len(paths)} PNG in {fig_dir}")
    if args.json:
        Path(args.json).write_text(as_json(result.estimates, rows))
    console.print(f"wrote {out} (robot {result.robot}); run it: python -m psg.sim --config {out}")
    return EXIT_OK
