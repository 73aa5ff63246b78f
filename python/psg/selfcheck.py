"""``python -m psg.selfcheck``: a short check that the native bridge loads and works."""

from __future__ import annotations

import sys


def main() -> int:
    from psg._native import NativeModuleMissing, needs_native

    try:
        with needs_native("psg.selfcheck"):
            from psg import _psg_io
    except NativeModuleMissing as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1

    print(f"psg._psg_io {_psg_io.__version__} loaded")
    return 0


if __name__ == "__main__":
    sys.exit(main())
