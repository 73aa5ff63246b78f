"""``python -m psg.evaluate``: entry point; the code is :mod:`psg.gan.evaluate`."""

import sys

from psg.gan.evaluate import main

if __name__ == "__main__":
    sys.exit(main())
