"""Feature layouts: the named, ordered measurement columns of a dataset and their groups.

The gripper's layout (:data:`GRIPPER`) is the default that ``psg-collect`` writes:
3 pressures, 3 flex voltages, 30 markers x 3 coordinates and 3 resultant forces.
:data:`SINGLE_FINGER` is the single finger's (planar markers, 2-axis force). Every other module reads sizes and column sets from a
:class:`FeatureLayout` (usually the one stored in ``meta/info.json``), never from
literal counts, so a single finger, a continuum body or an imported recording works
the same way.

Groups follow issue 7: ``inputs`` (what the inference model sees), ``targets`` with
named sub-groups (what it predicts; NRMSE is reported per sub-group) and optional
``labels`` (episode metadata keys such as scenario and behaviour, not columns).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

from psg import PsgError

FEATURE_DTYPE = "float64"  # every feature column is float64; NaN marks a missing value


class LayoutError(PsgError, ValueError):
    """A feature layout (or the ``groups`` of an info.json) is inconsistent."""


@dataclass(frozen=True)
class FeatureLayout:
    """Ordered feature names with units and groups.

    ``groups`` has the shape ``{"inputs": [...], "targets": {"sub": [...], ...},
    "labels": [...]}``; every name in ``inputs`` and ``targets`` must be a feature.
    """

    names: tuple[str, ...]  # column order of every (T, F) array
    units: Mapping[str, str]  # feature name -> unit string ("kPa", "V", "mm", "N")
    groups: Mapping[str, Any]  # {"inputs": [...], "targets": {sub: [...]}, "labels": [...]}
    dtypes: Mapping[str, str] = field(default_factory=dict)  # name -> dtype; default float64

    def __post_init__(self) -> None:
        names = tuple(self.names)
        object.__setattr__(self, "names", names)
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise LayoutError(f"duplicate feature names: {dup}")
        missing_units = [n for n in names if n not in self.units]
        if missing_units:
            raise LayoutError(f"features without a unit: {missing_units[:5]}")
        object.__setattr__(self, "units", {n: str(self.units[n]) for n in names})
        object.__setattr__(self, "dtypes", {n: str(self.dtypes.get(n, FEATURE_DTYPE)) for n in names})
        object.__setattr__(self, "groups", normalise_groups(self.groups, names))

    # --- sizes and column sets ---------------------------------------------------------
    @property
    def n_features(self) -> int:
        return len(self.names)

    @property
    def inputs(self) -> list[str]:
        return list(self.groups["inputs"])

    @property
    def targets(self) -> dict[str, list[str]]:
        return {k: list(v) for k, v in self.groups["targets"].items()}

    @property
    def target_names(self) -> list[str]:
        """All target features, sub-groups concatenated in declaration order."""
        return [n for sub in self.groups["targets"].values() for n in sub]

    @property
    def labels(self) -> list[str]:
        return list(self.groups.get("labels", []))

    def index(self, names: Iterable[str]) -> list[int]:
        """Column indices of ``names`` in this layout (raises ``KeyError`` naming the unknown one)."""
        pos = {n: i for i, n in enumerate(self.names)}
        out = []
        for n in names:
            if n not in pos:
                raise KeyError(f"unknown feature {n!r}")
            out.append(pos[n])
        return out

    # --- (de)serialisation in meta/info.json --------------------------------------------
    def to_json(self) -> dict[str, Any]:
        return {
            "feature_names": list(self.names),
            "units": dict(self.units),
            "dtypes": dict(self.dtypes),
            "groups": {
                "inputs": self.inputs,
                "targets": self.targets,
                "labels": self.labels,
            },
        }

    @classmethod
    def from_json(cls, info: Mapping[str, Any]) -> FeatureLayout:
        return cls(
            names=tuple(info["feature_names"]),
            units=info["units"],
            groups=info.get("groups") or default_groups(info["feature_names"]),
            dtypes=info.get("dtypes") or {},
        )


def normalise_groups(groups: Mapping[str, Any] | None, names: Iterable[str]) -> dict[str, Any]:
    """Check ``groups`` against ``names`` and return it in canonical form."""
    names = list(names)
    if groups is None:
        return default_groups(names)
    known = set(names)
    if "inputs" not in groups or "targets" not in groups:
        raise LayoutError("groups needs 'inputs' and 'targets'")
    inputs = [str(n) for n in groups["inputs"]]
    targets_raw = groups["targets"]
    if not isinstance(targets_raw, Mapping):  # a flat list is one sub-group called "all"
        targets_raw = {"all": list(targets_raw)}
    targets = {str(k): [str(n) for n in v] for k, v in targets_raw.items()}
    for where, cols in [("inputs", inputs)] + [(f"targets.{k}", v) for k, v in targets.items()]:
        unknown = [n for n in cols if n not in known]
        if unknown:
            raise LayoutError(f"groups.{where} names unknown features: {unknown[:5]}")
        if not cols:
            raise LayoutError(f"groups.{where} is empty")
    overlap = set(inputs) & {n for v in targets.values() for n in v}
    if overlap:
        raise LayoutError(f"features both input and target: {sorted(overlap)[:5]}")
    return {"inputs": inputs, "targets": targets, "labels": [str(x) for x in groups.get("labels", [])]}


def default_groups(names: Iterable[str]) -> dict[str, Any]:
    """Groups for a layout that declares none: everything is one target group, no inputs.

    Only the gripper layout has known inputs; anything else must declare its groups.
    """
    names = list(names)
    if tuple(names) == GRIPPER.names:
        return GRIPPER.to_json()["groups"]
    raise LayoutError("a dataset that is not the gripper layout must declare its groups")


# --- the gripper (PSG) -------------------------------------------------------------------
N_FINGERS = 3  # the gripper's fingers (one pressure channel and one flex sensor each)
N_MARKERS_PER_FINGER = 10  # OptiTrack markers along each finger
AXES = ("x", "y", "z")

PRESSURE_NAMES = tuple(f"pressure_{i}" for i in range(1, N_FINGERS + 1))  # kPa gauge
FLEX_NAMES = tuple(f"flex_{i}" for i in range(1, N_FINGERS + 1))  # V at the divider
MARKER_NAMES = tuple(
    f"marker_f{f}_m{m:02d}_{a}"
    for f in range(1, N_FINGERS + 1)
    for m in range(1, N_MARKERS_PER_FINGER + 1)
    for a in AXES
)  # mm, motion-capture frame
FORCE_NAMES = tuple(f"force_{a}" for a in AXES)  # N, resultant at the load cell


def marker_name(finger: int, marker: int, axis: str) -> str:
    """``marker_f{finger}_m{marker:02d}_{axis}``, 1-based finger and marker."""
    return f"marker_f{finger}_m{marker:02d}_{axis}"


def rig_layout(
    n_fingers: int, marker_axes: tuple[str, ...] = AXES, force_axes: tuple[str, ...] = AXES
) -> FeatureLayout:
    """The layout a psg rig records: per finger a pressure and a flex voltage (the inputs),
    ``N_MARKERS_PER_FINGER`` markers with ``marker_axes`` coordinates and the load cell's
    ``force_axes`` (the targets ``markers`` and ``force``), labelled by scenario and behaviour.

    The gripper measures 3D markers and a 3-axis force; a single finger bends in a plane,
    so it records only the in-plane coordinates and force axes.
    """
    pressures = tuple(f"pressure_{i}" for i in range(1, n_fingers + 1))
    flexes = tuple(f"flex_{i}" for i in range(1, n_fingers + 1))
    markers = tuple(
        marker_name(f, m, a)
        for f in range(1, n_fingers + 1)
        for m in range(1, N_MARKERS_PER_FINGER + 1)
        for a in marker_axes
    )
    forces = tuple(f"force_{a}" for a in force_axes)
    units = {
        **{n: "kPa" for n in pressures},
        **{n: "V" for n in flexes},
        **{n: "mm" for n in markers},
        **{n: "N" for n in forces},
    }
    groups = {
        "inputs": list(flexes + pressures),
        "targets": {"force": list(forces), "markers": list(markers)},
        "labels": ["scenario", "behaviour"],
    }
    return FeatureLayout(names=pressures + flexes + markers + forces, units=units, groups=groups)


def _gripper() -> FeatureLayout:
    return rig_layout(N_FINGERS)


GRIPPER: FeatureLayout = _gripper()
FEATURE_NAMES: tuple[str, ...] = GRIPPER.names
UNITS: dict[str, str] = dict(GRIPPER.units)
GROUPS: dict[str, Any] = GRIPPER.to_json()["groups"]

# --- the single pneumatic soft finger (PSF) ------------------------------------------------
# One finger bending in the x-z plane (the emulator's `robot = "psf"`): 1 pressure + 1 flex
# in, a 2-axis contact force (Fx, Fz) and 10 planar markers (x, z) out, 24 features.
PLANAR_AXES = ("x", "z")
SINGLE_FINGER: FeatureLayout = rig_layout(1, marker_axes=PLANAR_AXES, force_axes=PLANAR_AXES)
