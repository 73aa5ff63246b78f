"""Dispatch ``python -m psg.bench NAME ...`` to ``psg.bench.NAME.main(argv)``."""

from __future__ import annotations

import importlib
import pkgutil
import sys

import psg.bench as _pkg
from psg._native import NativeModuleMissing, needs_native


def _available() -> list[str]:
    return sorted(m.name for m in pkgutil.iter_modules(_pkg.__path__) if not m.name.startswith("_"))


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    names = _available()
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: python -m psg.bench {" + ",".join(names) + "} [--json] [options]")
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in names:
        print(f"unknown benchmark {name!r}; available: {', '.join(names)}", file=sys.stderr)
        return 2
    try:
        with needs_native(f"python -m psg.bench {name}"):
            return int(importlib.import_module(f"psg.bench.{name}").main(rest) or 0)
    except NativeModuleMissing as exc:  # sampler, decode, dtw, sim and collect time native code
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
