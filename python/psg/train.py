"""``python -m psg.train``: entry point; the code is :mod:`psg.gan.train`."""

import sys

from psg.gan.train import main

if __name__ == "__main__":
    sys.exit(main())
