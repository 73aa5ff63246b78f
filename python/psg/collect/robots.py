"""The robots ``psg-collect`` and the emulator know: a name, the channel count INFO reports,
and the feature layout a recording of it has.

``psg`` (the 3-finger gripper) is the default; ``psf`` is the single pneumatic soft finger
(1 channel, planar markers, 2-axis force), the emulator's ``robot = "psf"``. A rig on a real
port is recognised by INFO's channel count unless ``--robot`` names it; a name that
contradicts INFO is an error, never a silently wrong layout.
"""

from __future__ import annotations

from dataclasses import dataclass

from psg import PsgError
from psg.dataset.features import GRIPPER, SINGLE_FINGER, FeatureLayout


class RobotError(PsgError, ValueError):
    """An unknown robot name, or one whose channel count contradicts the device's INFO."""


@dataclass(frozen=True)
class Robot:
    name: str  # "psg" | "psf", as the emulator's config spells it
    description: str  # one line for messages
    n_channels: int  # pressure channels (fingers) its board reports in INFO
    layout: FeatureLayout  # the features a recording of it has, with groups and units


ROBOTS: dict[str, Robot] = {
    "psg": Robot("psg", "3-finger pneumatic soft gripper", 3, GRIPPER),
    "psf": Robot("psf", "single pneumatic soft finger", 1, SINGLE_FINGER),
}
DEFAULT_ROBOT = "psg"


def robot(name: str) -> Robot:
    """The robot called ``name`` (``RobotError`` lists the known ones)."""
    try:
        return ROBOTS[name]
    except KeyError:
        raise RobotError(f"unknown robot {name!r}; known: {', '.join(ROBOTS)}") from None


def robot_for_device(n_channels: int, name: str | None = None) -> Robot:
    """The robot behind a board whose INFO reports ``n_channels``: the one ``name``
    says (checked against the count), or the only known robot with that count."""
    if name is not None:
        r = robot(name)
        if r.n_channels != n_channels:
            raise RobotError(
                f"--robot {name} is a {r.description} with {r.n_channels} channel(s), "
                f"but the device's INFO reports {n_channels}"
            )
        return r
    matches = [r for r in ROBOTS.values() if r.n_channels == n_channels]
    if len(matches) != 1:
        known = ", ".join(f"{r.name} ({r.n_channels})" for r in ROBOTS.values())
        raise RobotError(
            f"the device's INFO reports {n_channels} channel(s); no single known robot has that "
            f"many (known: {known}); name one with --robot"
        )
    return matches[0]


def sampler_sources(robot: Robot) -> dict[str, str]:
    """The sampler column of every rig feature of ``robot``'s layout, as the bridge names them
    (``psg._psg_io.feature_columns``; features no rig measures are left out, so they record as
    NaN and are listed as unmapped)."""
    from psg._psg_io import feature_columns

    columns = feature_columns(robot.name)
    return {n: columns[n] for n in robot.layout.names if n in columns}
