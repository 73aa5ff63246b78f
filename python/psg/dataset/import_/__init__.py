"""Importing external recordings (CSV, Parquet, NumPy, MATLAB) into a psg dataset via a TOML map.

``python -m psg.dataset import FILE... --map MAP.toml --out DIR``; the map format and two
worked examples are in ``docs/import.md``. Modules, one concern each:

- :mod:`.mapfile`  parse and validate the map on its own
- :mod:`.readers`  read a file into named arrays (CSV, Parquet, .npy, .npz; pickles refused)
- :mod:`.matlab`   MATLAB v5-v7 (scipy) and v7.3 (HDF5, transposed back to MATLAB's shape)
- :mod:`.extract`  fit the map to one recording: select, expand, scale, check
- :mod:`.run`      all files -> one dataset, written atomically with ``write_dataset``
"""

from .errors import MapError, PickleRefusedError, SourceFileError
from .extract import Extracted, extract
from .mapfile import FeatureSpec, FileRule, ImportMap, load_map, parse_map
from .readers import Recording, read_recording
from .run import ImportedFile, ImportResult, import_recordings

__all__ = [
    "Extracted",
    "FeatureSpec",
    "FileRule",
    "ImportMap",
    "ImportResult",
    "ImportedFile",
    "MapError",
    "PickleRefusedError",
    "Recording",
    "SourceFileError",
    "extract",
    "import_recordings",
    "load_map",
    "parse_map",
    "read_recording",
]
