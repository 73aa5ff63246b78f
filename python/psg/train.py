"""``python -m psg.train``: entry point; the command line is :mod:`psg.gan.cli`, the training :mod:`psg.gan.train`."""

import sys

from psg.gan.cli import main

if __name__ == "__main__":
    sys.exit(main())
