"""``psg-collect``: recording episodes from the rig or the emulator (see :mod:`psg.collect.cli`)."""
