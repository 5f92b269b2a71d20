"""The impedance database: obstacle classes with their Table I parameters and natural-language descriptions.

The packaged default (``data_files/impedance_database.yaml``) holds the paper's Table I. A user file with the
same layout extends it with new classes, scenarios and descriptions (:func:`load_database`). Every file
is validated on load: unknown keys, wrong types, non-positive or NaN values, duplicate names, duplicate
YAML keys and descriptions claimed by two entries raise :class:`~impedance_diffusion.errors.ConfigError`
naming the file, the field and the value.

File layout::

    version: "1.0.0"            # required, a string
    description: "..."          # optional
    classes:                    # required, a list
      - name: chair             # lower-case identifier; 'unknown' is reserved
        soft: false             # optional, default false (true: soft obstacle, e.g. a human)
        drone_drone:    {mass_kg: 1, stiffness_n_per_m: 7, damping_ns_per_m: 3}
        drone_obstacle: {mass_kg: 0.8, stiffness_n_per_m: 10, damping_ns_per_m: 5.5}
        separation_distance_m: 0.5
        obstacle_deflection_m: 0.8
        global_path_tolerance_m: 0.4
        max_speed_near_m_s: 1.2       # optional, with speed_limit_radius_m: every drone within that surface
        speed_limit_radius_m: 0.8     # distance of an obstacle of the class flies at most this fast
        min_clearance_m: 0.3          # optional: smallest drone-to-surface distance to the class, metres
        descriptions: ["a chair", ...]
    scenarios:                  # optional: whole-scene descriptions mapping to a set of classes
      - name: chairs_and_person
        classes: [chair, human]
        descriptions: ["chairs and a person", ...]
    ignore: ["the white background", ...]   # optional: phrases that name no obstacle
    conservative: {...}         # optional: parameters for unknown obstacles (same keys as a class, minus
                                # name/descriptions); derived with ``most_cautious`` when absent
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from impedance_diffusion import yaml_io
from impedance_diffusion.errors import field_error
from impedance_diffusion.retrieval.parameters import (
    UNKNOWN_CLASS,
    ImpedanceParameters,
    LinkImpedance,
    ParameterTable,
    most_cautious,
)

logger = logging.getLogger(__name__)

DEFAULT_DATABASE_NAME = "impedance_database.yaml"
_NAME_RE = re.compile(r"^[a-z][a-z0-9_]*$")
_TOP_KEYS = {"version", "description", "classes", "scenarios", "ignore", "conservative"}
_LINK_KEYS = ("mass_kg", "stiffness_n_per_m", "damping_ns_per_m")
_PATH_KEYS = ("separation_distance_m", "obstacle_deflection_m", "global_path_tolerance_m")
_LIMIT_KEYS = ("max_speed_near_m_s", "speed_limit_radius_m")
_PARAM_KEYS = {"drone_drone", "drone_obstacle", "soft", "min_clearance_m", *_PATH_KEYS, *_LIMIT_KEYS}
_CLASS_KEYS = {"name", "descriptions", *_PARAM_KEYS}
_SCENARIO_KEYS = {"name", "classes", "descriptions"}


@dataclass(frozen=True)
class ClassEntry:
    """One obstacle class.

    Attributes:
        name: lower-case class name (``cylinder``, ``chair`` ...).
        params: its impedance parameters.
        descriptions: natural-language descriptions indexed for retrieval (at least one).
    """

    name: str
    params: ImpedanceParameters
    descriptions: tuple[str, ...]


@dataclass(frozen=True)
class ScenarioEntry:
    """A whole-scene description mapping to a set of classes (mixed obstacle scenes).

    Attributes:
        name: lower-case scenario name.
        classes: the classes present in such a scene (known class names, no repeats).
        descriptions: natural-language scene descriptions indexed for retrieval.
    """

    name: str
    classes: tuple[str, ...]
    descriptions: tuple[str, ...]


@dataclass(frozen=True)
class ImpedanceDatabase:
    """A validated impedance database.

    Attributes:
        version: the file's version string (``a+b`` for a database extended by a user file).
        classes: the obstacle classes, in file order.
        scenarios: the scenario-level entries.
        ignore: phrases that name no obstacle (background, arena, the drones themselves).
        conservative: parameters for unknown obstacles.
        conservative_explicit: True when ``conservative`` was given in a file rather than derived.
        sources: the files (or other origins) the database was read from.
    """

    version: str
    classes: tuple[ClassEntry, ...]
    scenarios: tuple[ScenarioEntry, ...] = ()
    ignore: tuple[str, ...] = ()
    conservative: ImpedanceParameters | None = None
    conservative_explicit: bool = False
    sources: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.conservative is None:
            object.__setattr__(self, "conservative", most_cautious({c.name: c.params for c in self.classes}))

    @property
    def class_names(self) -> tuple[str, ...]:
        """Names of the classes, in file order."""
        return tuple(c.name for c in self.classes)

    def get_class(self, name: str) -> ClassEntry:
        """The entry of class ``name``; raises ConfigError when the database has no such class."""
        for entry in self.classes:
            if entry.name == name:
                return entry
        raise field_error(self._source, "classes", name, f"no such class (known: {list(self.class_names)})")

    def parameter_table(self) -> ParameterTable:
        """The :class:`ParameterTable` of this database (what the swarm controller reads)."""
        return ParameterTable({c.name: c.params for c in self.classes}, self.conservative, self.version)

    def to_dict(self) -> dict[str, Any]:
        """The database in the file layout (conservative always written out)."""
        return {
            "version": self.version,
            "classes": [
                {"name": c.name, **c.params.to_dict(), "descriptions": list(c.descriptions)}
                for c in self.classes
            ],
            "scenarios": [
                {"name": s.name, "classes": list(s.classes), "descriptions": list(s.descriptions)}
                for s in self.scenarios
            ],
            "ignore": list(self.ignore),
            "conservative": self.conservative.to_dict(),
        }

    @property
    def content_hash(self) -> str:
        """SHA-256 (hex) of the canonical JSON of :meth:`to_dict`: changes with any value or description."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"), ensure_ascii=True)
        return hashlib.sha256(text.encode("utf-8")).hexdigest()

    def merged(self, other: ImpedanceDatabase, allow_override: bool = False) -> ImpedanceDatabase:
        """This database extended by ``other`` (new classes, scenarios and ignore phrases appended).

        Args:
            other: the extension, typically a user file.
            allow_override: when True a class or scenario of ``other`` with a known name replaces the
                existing one; when False such a name raises ConfigError.

        Returns:
            The merged database; its conservative set is ``other``'s if given there, else this one's if
            given explicitly, else derived from all merged classes.
        """
        source = other._source
        classes = {c.name: c for c in self.classes}
        for entry in other.classes:
            if entry.name in classes and not allow_override:
                raise field_error(source, "classes", entry.name, "class already defined in the base database")
            if entry.name in classes:
                logger.info("class %r of %s replaces the base definition", entry.name, source)
            classes[entry.name] = entry
        scenarios = {s.name: s for s in self.scenarios}
        for entry in other.scenarios:
            if entry.name in scenarios and not allow_override:
                raise field_error(
                    source, "scenarios", entry.name, "scenario already defined in the base database"
                )
            scenarios[entry.name] = entry
        ignore = tuple(dict.fromkeys((*self.ignore, *other.ignore)))
        if other.conservative_explicit:
            conservative, explicit = other.conservative, True
        elif self.conservative_explicit:
            conservative, explicit = self.conservative, True
        else:
            conservative, explicit = None, False
        merged = ImpedanceDatabase(
            version=f"{self.version}+{other.version}",
            classes=tuple(classes.values()),
            scenarios=tuple(scenarios.values()),
            ignore=ignore,
            conservative=conservative,
            conservative_explicit=explicit,
            sources=(*self.sources, *other.sources),
        )
        _check_consistency(merged, source)
        return merged

    @property
    def _source(self) -> str:
        return " + ".join(self.sources) if self.sources else "<impedance database>"


def read_yaml(path: str | Path) -> Any:
    """Read a YAML file through :func:`impedance_diffusion.yaml_io.read_yaml` (duplicate keys, aliases refused)."""
    return yaml_io.read_yaml(path, expect=None)


def default_database_path() -> Path:
    """Path of the packaged default database (the paper's Table I)."""
    return Path(str(resources.files("impedance_diffusion") / "data_files" / DEFAULT_DATABASE_NAME))


def load_database(
    path: str | Path | None = None, *, extend: bool = True, allow_override: bool = False
) -> ImpedanceDatabase:
    """Load and validate an impedance database.

    Args:
        path: a database file; None loads the packaged default.
        extend: when True (default) ``path`` extends the packaged default; when False it is used alone.
        allow_override: let classes/scenarios of ``path`` replace default ones of the same name.

    Returns:
        The validated :class:`ImpedanceDatabase`.

    Raises:
        ConfigError: the file is unreadable or invalid (message names file, field and value).
    """
    default = parse_database(read_yaml(default_database_path()), str(default_database_path()))
    if path is None:
        return default
    user = parse_database(read_yaml(path), str(path))
    return default.merged(user, allow_override=allow_override) if extend else user


def default_parameter_table() -> ParameterTable:
    """The :class:`ParameterTable` of the packaged default database (the paper's Table I)."""
    return load_database().parameter_table()


def parse_database(data: Any, source: str) -> ImpedanceDatabase:
    """Validate the parsed YAML ``data`` of a database file and build the :class:`ImpedanceDatabase`.

    Args:
        data: the parsed YAML document.
        source: the file name (or other origin) used in error messages.
    """
    if not isinstance(data, dict):
        raise field_error(source, "<document>", type(data).__name__, "must be a mapping")
    _check_keys(source, "", data, _TOP_KEYS)
    version = data.get("version")
    if not isinstance(version, str) or not version.strip():
        raise field_error(source, "version", version, "required, a non-empty string (quote numbers)")
    if "description" in data and not isinstance(data["description"], str):
        raise field_error(source, "description", data["description"], "must be a string")
    raw_classes = data.get("classes")
    if not isinstance(raw_classes, list) or not raw_classes:
        raise field_error(source, "classes", raw_classes, "required, a non-empty list")
    classes = tuple(_parse_class(source, f"classes[{i}]", item) for i, item in enumerate(raw_classes))
    raw_scenarios = data.get("scenarios", [])
    if not isinstance(raw_scenarios, list):
        raise field_error(source, "scenarios", raw_scenarios, "must be a list")
    scenarios = tuple(
        _parse_scenario(source, f"scenarios[{i}]", item) for i, item in enumerate(raw_scenarios)
    )
    ignore = _parse_texts(source, "ignore", data.get("ignore", []), allow_empty=True)
    conservative = None
    if "conservative" in data:
        conservative = _parse_params(source, "conservative", data["conservative"], default_soft=True)
    database = ImpedanceDatabase(
        version=version.strip(),
        classes=classes,
        scenarios=scenarios,
        ignore=ignore,
        conservative=conservative,
        conservative_explicit=conservative is not None,
        sources=(source,),
    )
    _check_consistency(database, source)
    return database


def _check_consistency(db: ImpedanceDatabase, source: str) -> None:
    """Names unique, scenario classes known, and no description claimed by two entries."""
    seen: dict[str, str] = {}
    for kind, entries in (("classes", db.classes), ("scenarios", db.scenarios)):
        for i, entry in enumerate(entries):
            if entry.name in seen:
                raise field_error(
                    source, f"{kind}[{i}].name", entry.name, f"duplicate name (also {seen[entry.name]})"
                )
            seen[entry.name] = kind
    known = set(db.class_names)
    for i, scenario in enumerate(db.scenarios):
        for cls in scenario.classes:
            if cls not in known:
                raise field_error(
                    source, f"scenarios[{i}].classes", cls, f"unknown class (known: {sorted(known)})"
                )
    owner: dict[str, str] = {}
    entries = [(c.name, c.descriptions) for c in db.classes] + [
        (s.name, s.descriptions) for s in db.scenarios
    ]
    entries.append(("ignore", db.ignore))
    for name, texts in entries:
        for text in texts:
            key = " ".join(text.lower().split())
            if key in owner:
                where = "twice" if owner[key] == name else f"also in '{owner[key]}'"
                raise field_error(source, f"{name}.descriptions", text, f"duplicate description ({where})")
            owner[key] = name


def _check_keys(source: str, prefix: str, data: dict, allowed: set[str]) -> None:
    for key in data:
        if key not in allowed:
            field = f"{prefix}.{key}" if prefix else str(key)
            raise field_error(source, field, data[key], f"unknown key (allowed: {sorted(allowed)})")


def _parse_name(source: str, field: str, value: Any) -> str:
    if not isinstance(value, str) or not _NAME_RE.match(value):
        raise field_error(
            source, field, value, "must be a lower-case identifier like 'chair' or 'traffic_cone'"
        )
    if value == UNKNOWN_CLASS:
        raise field_error(source, field, value, "the name 'unknown' is reserved for unidentified obstacles")
    return value


def _parse_texts(source: str, field: str, value: Any, allow_empty: bool = False) -> tuple[str, ...]:
    if not isinstance(value, list) or (not value and not allow_empty):
        raise field_error(source, field, value, "must be a non-empty list of strings")
    texts = []
    for j, text in enumerate(value):
        if not isinstance(text, str) or not text.strip():
            raise field_error(source, f"{field}[{j}]", text, "must be a non-empty string")
        texts.append(" ".join(text.split()))
    return tuple(texts)


def _number(source: str, field: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise field_error(source, field, value, "must be a number")
    if not math.isfinite(value) or value <= 0:
        raise field_error(source, field, value, "must be a finite number > 0")
    return float(value)


def _parse_link(source: str, field: str, value: Any) -> LinkImpedance:
    if not isinstance(value, dict):
        raise field_error(source, field, value, f"must be a mapping with keys {list(_LINK_KEYS)}")
    _check_keys(source, field, value, set(_LINK_KEYS))
    for key in _LINK_KEYS:
        if key not in value:
            raise field_error(source, f"{field}.{key}", None, "required")
    return LinkImpedance(**{key: _number(source, f"{field}.{key}", value[key]) for key in _LINK_KEYS})


def _parse_params(source: str, field: str, value: Any, default_soft: bool) -> ImpedanceParameters:
    if not isinstance(value, dict):
        raise field_error(source, field, value, "must be a mapping")
    _check_keys(source, field, value, _PARAM_KEYS)
    for key in ("drone_drone", "drone_obstacle", *_PATH_KEYS):
        if key not in value:
            raise field_error(source, f"{field}.{key}", None, "required")
    soft = value.get("soft", default_soft)
    if not isinstance(soft, bool):
        raise field_error(source, f"{field}.soft", soft, "must be true or false")
    return ImpedanceParameters(
        drone_drone=_parse_link(source, f"{field}.drone_drone", value["drone_drone"]),
        drone_obstacle=_parse_link(source, f"{field}.drone_obstacle", value["drone_obstacle"]),
        soft=soft,
        **{key: _number(source, f"{field}.{key}", value[key]) for key in _PATH_KEYS},
        **_parse_speed_limit(source, field, value),
        **_parse_min_clearance(source, field, value),
    )


def _parse_min_clearance(source: str, field: str, value: dict) -> dict[str, float]:
    """The optional ``min_clearance_m`` of the class (a number > 0), or nothing."""
    if "min_clearance_m" not in value:
        return {}
    return {"min_clearance_m": _number(source, f"{field}.min_clearance_m", value["min_clearance_m"])}


def _parse_speed_limit(source: str, field: str, value: dict) -> dict[str, float]:
    """The optional speed limit near the class: both keys or neither."""
    given = [key for key in _LIMIT_KEYS if key in value]
    if len(given) == 1:
        missing = next(key for key in _LIMIT_KEYS if key not in value)
        raise field_error(source, f"{field}.{missing}", None, f"required with {given[0]}")
    return {key: _number(source, f"{field}.{key}", value[key]) for key in given}


def _parse_class(source: str, field: str, item: Any) -> ClassEntry:
    if not isinstance(item, dict):
        raise field_error(source, field, item, "must be a mapping")
    _check_keys(source, field, item, _CLASS_KEYS)
    name = _parse_name(source, f"{field}.name", item.get("name"))
    params_data = {k: v for k, v in item.items() if k in _PARAM_KEYS}
    params = _parse_params(source, field, params_data, default_soft=False)
    descriptions = _parse_texts(source, f"{field}.descriptions", item.get("descriptions"))
    return ClassEntry(name=name, params=params, descriptions=descriptions)


def _parse_scenario(source: str, field: str, item: Any) -> ScenarioEntry:
    if not isinstance(item, dict):
        raise field_error(source, field, item, "must be a mapping")
    _check_keys(source, field, item, _SCENARIO_KEYS)
    name = _parse_name(source, f"{field}.name", item.get("name"))
    classes = item.get("classes")
    if not isinstance(classes, list) or not classes or not all(isinstance(c, str) for c in classes):
        raise field_error(source, f"{field}.classes", classes, "must be a non-empty list of class names")
    if len(set(classes)) != len(classes):
        raise field_error(source, f"{field}.classes", classes, "lists a class twice")
    descriptions = _parse_texts(source, f"{field}.descriptions", item.get("descriptions"))
    return ScenarioEntry(name=name, classes=tuple(classes), descriptions=descriptions)
