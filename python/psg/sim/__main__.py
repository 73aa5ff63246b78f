"""``python -m psg.sim [...]`` runs the emulator; ``python -m psg.sim fit DATASET ...`` fits its plant."""

import sys

if len(sys.argv) > 1 and sys.argv[1] == "fit":
    from psg.sim.fit.cli import main as fit_main

    sys.exit(fit_main(sys.argv[2:]))
else:
    from psg.sim.runner import main

    sys.exit(main())
