"""The import map (TOML): which variable of a recording becomes which feature, and the labels.

Format (``docs/import.md`` has the worked examples)::

    [dataset]
    fps = 10.0                 # Hz, required: the sampling rate of every file
    on_nan = "error"           # or "missing": keep NaN as a flagged missing value
    robot = "psf"              # optional free text, kept in meta/info.json

    [[feature]]
    name = "flex"              # feature name; {i} {j} {k} expand the remaining axes (from 1)
    source = "Flex"            # the variable (a column in CSV/Parquet)
    index = [0]                # optional, 0-based, into the per-sample axes (after the sample axis)
    unit = "V"
    scale = 1.0                # stored value = raw * scale + offset
    offset = 0.0
    group = "inputs"           # "inputs" | "targets.<sub-group>" | "labels"
    sample_axis = 0            # optional: the axis that runs over samples

    [[file]]
    path_glob = "*osc*free*"   # matched against the end of each recording's path; first match wins
    scenario = "osc-free"
    behaviour = "free"
    labels = { actuation = "oscillatory" }   # optional further labels

This module only parses and validates the map on its own; fitting it to a recording's
variables is :mod:`psg.dataset.import_.extract`.
"""

from __future__ import annotations

import math
import string
import sys
from dataclasses import dataclass, field
from pathlib import Path, PurePath
from typing import Any, Mapping

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from ..files import INDEX_REQUIRED
from .errors import MapError

NAN_POLICIES = ("error", "missing")  # on_nan: reject NaN, or keep it as a flagged missing value
PLACEHOLDERS = ("i", "j", "k")  # name placeholders, one per remaining axis, in axis order
QUALITY_NAMES = {"frame_index", "timestamp", "flags"}  # columns an imported episode file already has
# Episode index keys written by the dataset itself: a label may not take their name.
RESERVED_LABELS = set(INDEX_REQUIRED) | {
    "end_reason",
    "start_wall_time",
    "software_version",
    "calibration_hash",
    "source",
    "source_file",
    "source_format",
    "source_sha256",
    "drops",
    "overruns",
    "crc_errors",
}

_TOP_KEYS = {"dataset", "feature", "file"}
_DATASET_KEYS = {"fps", "on_nan", "robot"}
_FEATURE_KEYS = {"name", "source", "index", "unit", "scale", "offset", "group", "sample_axis"}
_FILE_KEYS = {"path_glob", "scenario", "behaviour", "labels"}


@dataclass(frozen=True)
class FeatureSpec:
    """One ``[[feature]]`` table: one feature, or a template that expands an array into several."""

    key: str  # where in the map, for messages: "feature#3"
    name: str  # the feature name, or a template with {i} {j} {k}
    source: str  # the variable of the recording
    index: tuple[int, ...]  # 0-based index into the per-sample axes; () takes all of them
    unit: str  # unit of the stored (scaled) value; "" for labels
    scale: float  # stored = raw * scale + offset
    offset: float
    group: str  # "inputs", "targets.<sub>" or "labels"
    sample_axis: int  # the variable's axis that runs over samples (0 unless stored transposed)

    def error(
        self, path: str | Path, field: str | None, message: str, variables: dict[str, str] | None = None
    ) -> MapError:
        """A ``MapError`` at ``<key>.<field>`` whose message names this feature."""
        where = f"{self.key}.{field}" if field else self.key
        return MapError(path, where, f"[[feature]] {self.name!r}: {message}", variables)

    @property
    def placeholders(self) -> list[str]:
        return template_fields(self.name)

    @property
    def is_label(self) -> bool:
        return self.group == "labels"


@dataclass(frozen=True)
class FileRule:
    """One ``[[file]]`` table: the labels of every recording whose path matches ``path_glob``."""

    key: str  # "file#2"
    path_glob: str  # matched with PurePath.match: against the end of the path
    labels: dict[str, Any]  # scenario, behaviour and the optional further labels

    def matches(self, path: str | Path) -> bool:
        return PurePath(path).match(self.path_glob)


@dataclass(frozen=True)
class ImportMap:
    path: str  # the map file, for messages
    fps: float  # Hz
    on_nan: str  # one of NAN_POLICIES
    robot: str | None  # free text describing the robot
    features: tuple[FeatureSpec, ...]  # in column order
    files: tuple[FileRule, ...] = field(default=())  # in matching order

    def rule_for(self, recording: str | Path) -> FileRule | None:
        """The first ``[[file]]`` whose glob matches; ``MapError`` if there are rules and none does."""
        if not self.files:
            return None
        for rule in self.files:
            if rule.matches(recording):
                return rule
        globs = ", ".join(repr(r.path_glob) for r in self.files)
        raise MapError(
            self.path, "file.path_glob", f"{Path(recording).name} matches no [[file]] path_glob (have {globs})"
        )


def template_fields(name: str) -> list[str]:
    """The placeholder names of a feature-name template, in order (``"m{i}_{j:02d}"`` -> ``["i", "j"]``)."""
    return [f for _, f, _, _ in string.Formatter().parse(name) if f is not None]


def load_map(path: str | Path) -> ImportMap:
    """Parse and validate a map file; ``MapError`` names the key at fault."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise MapError(path, None, f"cannot read the map ({e.strerror or e})") from None
    return parse_map(text, path)


def parse_map(text: str, path: str | Path = "<map>") -> ImportMap:
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise MapError(path, None, f"not valid TOML ({e})") from None
    _no_unknown_keys(raw, _TOP_KEYS, path, "")
    ds = raw.get("dataset")
    if not isinstance(ds, dict):
        raise MapError(path, "dataset", "missing [dataset] table (it holds fps, the sampling rate)")
    _no_unknown_keys(ds, _DATASET_KEYS, path, "dataset.")
    if "fps" not in ds:
        raise MapError(path, "dataset.fps", "missing: the sampling rate in Hz, e.g. fps = 10.0")
    fps = _number(ds["fps"], path, "dataset.fps")
    if not fps > 0:
        raise MapError(path, "dataset.fps", f"must be > 0, got {ds['fps']!r}")
    on_nan = ds.get("on_nan", "error")
    if on_nan not in NAN_POLICIES:
        raise MapError(path, "dataset.on_nan", f"must be one of {list(NAN_POLICIES)}, got {on_nan!r}")
    robot = ds.get("robot")
    if robot is not None and not isinstance(robot, str):
        raise MapError(path, "dataset.robot", "must be a string")

    tables = raw.get("feature")
    if not isinstance(tables, list) or not tables:
        raise MapError(path, "feature", "no [[feature]] tables: the map must declare at least one input and one target")
    features = tuple(_feature(t, n, path) for n, t in enumerate(tables, 1))
    for group in ("inputs", "targets"):
        if not any(f.group == group or f.group.startswith(group + ".") for f in features):
            raise MapError(
                path,
                "feature.group",
                f"no feature has group {group!r}" + (" (e.g. 'targets.force')" if group == "targets" else ""),
            )

    file_tables = raw.get("file", [])
    if not isinstance(file_tables, list):
        raise MapError(path, "file", "must be an array of tables: [[file]]")
    rules = tuple(_file_rule(t, n, path) for n, t in enumerate(file_tables, 1))
    return ImportMap(str(path), fps, on_nan, robot, features, rules)


def _feature(t: Any, n: int, path: str | Path) -> FeatureSpec:
    key = f"feature#{n}"
    if not isinstance(t, dict):
        raise MapError(path, key, "must be a table: [[feature]]")
    _no_unknown_keys(t, _FEATURE_KEYS, path, key + ".")
    for req in ("name", "source", "group"):
        if req not in t:
            raise MapError(path, f"{key}.{req}", "missing")
        if not isinstance(t[req], str) or not t[req]:
            raise MapError(path, f"{key}.{req}", f"must be a non-empty string, got {t[req]!r}")
    name, group = t["name"], t["group"]

    def fail(field: str, message: str) -> MapError:
        return MapError(path, f"{key}.{field}", f"[[feature]] {name!r}: {message}")

    try:
        fields = template_fields(name)
    except ValueError as e:
        raise fail("name", f"bad template ({e})") from None
    bad = [f for f in fields if f not in PLACEHOLDERS]
    if bad:
        raise fail("name", f"unknown placeholder {{{bad[0]}}}: use {{i}}, {{j}}, {{k}} for the remaining axes in order")
    if fields != list(PLACEHOLDERS[: len(fields)]):
        raise fail("name", f"placeholders must be {{i}}, {{j}}, {{k}} in that order, each once; got {fields}")
    if name in QUALITY_NAMES:
        raise fail("name", f"{name!r} is a quality column of every episode file; choose another name")
    if not (group in ("inputs", "labels") or (group.startswith("targets.") and len(group) > len("targets."))):
        raise fail(
            "group", f"unknown group {group!r}: use 'inputs', 'targets.<sub-group>' (e.g. 'targets.force') or 'labels'"
        )

    index = t.get("index", [])
    if isinstance(index, int) and not isinstance(index, bool):
        index = [index]
    if not isinstance(index, list) or not all(isinstance(i, int) and not isinstance(i, bool) for i in index):
        raise fail("index", f"must be a list of integers (0-based), got {index!r}")
    sample_axis = t.get("sample_axis", 0)
    if not isinstance(sample_axis, int) or isinstance(sample_axis, bool):
        raise fail("sample_axis", f"must be an integer, got {sample_axis!r}")

    if group == "labels":
        extra = [k for k in ("unit", "scale", "offset") if k in t]
        if extra:
            raise fail(extra[0], "a label is not a measurement: it takes no unit, scale or offset")
        if fields:
            raise fail("name", "a label names one episode label: no placeholders")
        if name in RESERVED_LABELS:
            raise fail("name", f"{name!r} is a key the dataset index writes itself; choose another label name")
        return FeatureSpec(key, name, t["source"], tuple(index), "", 1.0, 0.0, group, sample_axis)
    if "unit" not in t:
        raise fail("unit", "missing: every feature has a unit (e.g. 'V', 'kPa', 'mm', 'N')")
    if not isinstance(t["unit"], str) or not t["unit"]:
        raise fail("unit", f"must be a non-empty string, got {t['unit']!r}")
    scale = _number(t.get("scale", 1.0), path, f"{key}.scale")
    offset = _number(t.get("offset", 0.0), path, f"{key}.offset")
    return FeatureSpec(key, name, t["source"], tuple(index), t["unit"], scale, offset, group, sample_axis)


def _file_rule(t: Any, n: int, path: str | Path) -> FileRule:
    key = f"file#{n}"
    if not isinstance(t, dict):
        raise MapError(path, key, "must be a table: [[file]]")
    _no_unknown_keys(t, _FILE_KEYS, path, key + ".")
    glob = t.get("path_glob")
    if not isinstance(glob, str) or not glob:
        raise MapError(path, f"{key}.path_glob", "missing or empty: a glob such as '*osc_free*.mat'")
    extra = t.get("labels", {})
    if not isinstance(extra, dict):
        raise MapError(path, f"{key}.labels", "must be a table, e.g. labels = { actuation = 'random' }")
    labels: dict[str, Any] = {}
    for k in ("scenario", "behaviour"):
        if k in t:
            labels[k] = t[k]
    for k, v in extra.items():
        if k in labels:
            raise MapError(path, f"{key}.labels.{k}", f"{k!r} is given twice")
        labels[k] = v
    for k, v in labels.items():
        if k in RESERVED_LABELS:
            raise MapError(
                path, f"{key}.labels.{k}", f"{k!r} is a key the dataset index writes itself; choose another label name"
            )
        if not isinstance(v, (str, int, float, bool)):
            raise MapError(path, f"{key}.{k}", f"a label must be a string, number or boolean, got {v!r}")
    return FileRule(key, glob, labels)


def _no_unknown_keys(table: Mapping[str, Any], allowed: set[str], path: str | Path, prefix: str) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise MapError(path, prefix + unknown[0], f"unknown key (allowed here: {', '.join(sorted(allowed))})")


def _number(v: Any, path: str | Path, key: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise MapError(path, key, f"must be a finite number, got {v!r}")
    return float(v)
