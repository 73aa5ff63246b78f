"""``python -m psg.generate``: entry point; the code is :mod:`psg.gan.generate`."""

import sys

from psg.gan.generate import main

if __name__ == "__main__":
    sys.exit(main())
