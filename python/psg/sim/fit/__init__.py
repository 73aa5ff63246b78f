"""``python -m psg.sim fit DATASET --out plant.toml``: system identification of the emulator's
plant from a recorded or imported data set (docs/emulator.md, "Fitting a plant to a recording").

One concern a module: :mod:`.recording` reads the declared groups, :mod:`.regulator`,
:mod:`.bending`, :mod:`.sensors` and :mod:`.contact` estimate their parameter groups,
:mod:`.refine` the ones that need the whole plant, :mod:`.config` writes the file,
:mod:`.emulate` re-emulates the recording, :mod:`.compare` the statistics, :mod:`.report`
and :mod:`.figures` show them; :mod:`.cli` is the command.
"""

from .plant import FitResult, fit
from .recording import FitDataError, Recording, read_recording

__all__ = ["FitDataError", "FitResult", "Recording", "fit", "read_recording"]
