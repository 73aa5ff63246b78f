"""``python -m psg.collect`` is ``psg-collect``."""

import sys

from .cli import main

sys.exit(main())
