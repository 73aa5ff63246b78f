"""The fitted config file: the shipped ``psg.toml`` (every key documented) with the fitted
values put in place, so the file stays commented and loads wherever a config does."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import tomllib

from psg import PsgError


class PlantConfigError(PsgError, ValueError):
    """A plant config file that does not load (bad TOML, unknown key or bad value)."""


def default_text() -> str:
    from psg._psg_io import default_config_toml

    return default_config_toml()


def defaults() -> dict[str, Any]:
    """The shipped config as a dict (every key's default)."""
    return tomllib.loads(default_text())


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(float(f"{v:.6g}"))
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"no TOML form for {v!r}")


def render(values: dict[str, Any], header: str = "", base: str | None = None) -> str:
    """``base`` (the shipped file by default) with ``values`` ({"section.key" or "key": value})
    replacing the values of those lines; their comments stay. A key the file does not
    carry as an active line raises KeyError (the fitter writes only keys the plant has)."""
    lines = (base if base is not None else default_text()).splitlines()
    section, done = "", set()
    for i, line in enumerate(lines):
        m = re.match(r"^\[([A-Za-z_]+)\]", line)
        if m:
            section = m.group(1)
            continue
        m = re.match(r"^([A-Za-z_]+)(\s*=\s*)(\[[^\]]*\]|\"[^\"]*\"|[^#\s]+)(.*)$", line)
        if not m:
            continue
        key = f"{section}.{m.group(1)}" if section else m.group(1)
        if key in values:
            new = f"{m.group(1)}{m.group(2)}{_toml_value(values[key])}"
            comment = m.group(4).lstrip()
            col = len(line) - len(comment)  # keep the comment in its column
            lines[i] = new + " " * max(col - len(new), 1) + comment if comment else new
            done.add(key)
    missing = sorted(set(values) - done)
    if missing:
        raise KeyError(f"the config has no line for {missing}")
    text = "\n".join(lines) + "\n"
    return (header + text) if header else text


def check_loads(path: str | Path, robot: str = "psg") -> None:
    """Load ``path`` as the emulator would (one plant step on it); :class:`PlantConfigError` if it
    does not. Used before anything is written (``psg-collect --sim-config``, ``fit --out``)."""
    from psg._psg_io import ConfigError, plant_run

    p = Path(path)
    if not p.is_file():
        raise PlantConfigError(f"{p}: no such file")
    try:
        tomllib.loads(p.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise PlantConfigError(f"{p}: not valid TOML: {e}") from None
    try:
        plant_run(1, config=str(p), robot=robot)
    except (ConfigError, ValueError, OSError) as e:
        raise PlantConfigError(f"{p}: {e}") from None
