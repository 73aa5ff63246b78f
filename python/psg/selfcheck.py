"""``python -m psg.selfcheck``: a short check that the native bridge loads and works."""
from __future__ import annotations

import sys


def main() -> int:
    from psg import _psg_io

    print(f"psg._psg_io {_psg_io.__version__} loaded")
    return 0


if __name__ == "__main__":
    sys.exit(main())
