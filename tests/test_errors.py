"""Every exception class psg defines derives from ``psg.PsgError`` and keeps the built-in base
its callers catch. Found by reading every module of the package (``ast``), so a new exception
class that forgets the root fails here without being listed."""

from __future__ import annotations

import ast
import builtins
import importlib
from pathlib import Path

import psg

PACKAGE = Path(psg.__file__).parent


def _classes() -> dict[str, tuple[str, list[str]]]:
    """class name -> (module, base names) for every class in the package."""
    out = {}
    for path in PACKAGE.rglob("*.py"):
        module = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts).removesuffix(".__init__")
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef):
                bases = [
                    b.id if isinstance(b, ast.Name) else b.attr
                    for b in node.bases
                    if isinstance(b, (ast.Name, ast.Attribute))
                ]
                out[node.name] = (module, bases)
    return out


def _exception_classes() -> dict[str, tuple[str, list[str]]]:
    classes = _classes()

    def is_exception(name: str, seen: frozenset[str] = frozenset()) -> bool:
        builtin = getattr(builtins, name, None)
        if isinstance(builtin, type) and issubclass(builtin, BaseException):
            return True
        return name in classes and name not in seen and any(is_exception(b, seen | {name}) for b in classes[name][1])

    # A control-flow signal raised to unwind like Ctrl-C (a direct BaseException, as KeyboardInterrupt
    # is) is no error: deriving it from PsgError (an Exception) would let `except Exception` swallow it.
    return {
        n: c
        for n, c in classes.items()
        if n != "PsgError" and any(is_exception(b) for b in c[1]) and c[1] != ["BaseException"]
    }


def test_the_scan_finds_the_known_exception_classes() -> None:
    found = _exception_classes()
    assert {"DatasetError", "DataError", "CheckpointError", "PortError", "JournalError", "PickleRefusedError"} <= set(
        found
    )


def test_every_psg_exception_derives_from_psg_error() -> None:
    problems = []
    for name, (module, _) in sorted(_exception_classes().items()):
        if not issubclass(getattr(importlib.import_module(module), name), psg.PsgError):
            problems.append(f"{module}.{name}")
    assert problems == [], "not derived from PsgError"


# The built-in bases these had before PsgError joined them: code that catches those still works.
BUILTIN_BASES = {
    "psg.gan.data.DataError": ValueError,
    "psg.gan.checkpoint.CheckpointError": RuntimeError,
    "psg.gan.generate.LabelError": ValueError,
    "psg.experiment.data.ExperimentError": ValueError,
    "psg.collect.robots.RobotError": ValueError,
    "psg.dataset.features.LayoutError": ValueError,
    "psg.dataset.errors.DatasetFormatError": ValueError,
    "psg.dataset.errors.DatasetExistsError": FileExistsError,
    "psg.dataset.errors.DatasetMismatchError": ValueError,
    "psg.dataset.errors.DatasetLockedError": BlockingIOError,
}


def test_psg_exceptions_keep_their_builtin_bases() -> None:
    for qualified, base in BUILTIN_BASES.items():
        module, _, name = qualified.rpartition(".")
        assert issubclass(getattr(importlib.import_module(module), name), base), qualified
