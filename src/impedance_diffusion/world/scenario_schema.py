"""The JSON Schema (draft 2020-12) of scenario files and the Markdown field tables, generated from the field specs.

Both are built from :data:`~impedance_diffusion.world.scenario_fields.SECTIONS`, the table the loader validates
with, so the schema, the docs and the loader cannot drift apart. Cross-field rules (footprints inside the arena,
start and goal clear of obstacles, unique names) are stated in descriptions only; JSON Schema cannot express
them.
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from typing import Any

from impedance_diffusion.world.scenario import DEFAULT_SIZES_M, OBSTACLE_KINDS, SOFT_KINDS
from impedance_diffusion.world.scenario_fields import SECTIONS, SIZE_FIELDS, FieldSpec, section_fields

JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"

# -- JSON Schema ---------------------------------------------------------------------------------------------

_FINITE = {
    "type": "number",
    "minimum": -sys.float_info.max,
    "maximum": sys.float_info.max,
    # No real number is both > 0 and < 0, so only NaN (where every comparison is false) satisfies this.
    "not": {"exclusiveMinimum": 0, "exclusiveMaximum": 0},
    "description": "A finite number: the bounds reject infinities, the 'not' clause rejects NaN (YAML .nan).",
}
_POINT = {"type": "array", "items": {"$ref": "#/$defs/finite_number"}, "minItems": 2, "maxItems": 2}


def _describe(spec: FieldSpec) -> str:
    text = spec.description
    if spec.unit:
        text += f" Unit: {spec.unit}."
    if spec.default_text:
        text += f" Default: {spec.default_text}."
    return text


def _json_default(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


def _field_schema(spec: FieldSpec) -> dict[str, Any]:
    out: dict[str, Any]
    if spec.type == "number":
        out = {"$ref": "#/$defs/finite_number"}
        if spec.positive:
            out["exclusiveMinimum"] = 0
    elif spec.type == "integer":
        out = {"type": "integer"}
    elif spec.type == "string":
        out = {"type": "string"} if spec.choices is None else {"enum": list(spec.choices)}
    elif spec.type == "boolean":
        out = {"type": "boolean"}
    elif spec.type == "point":
        out = {"$ref": "#/$defs/point"}
    elif spec.type == "points":
        out = {"type": "array", "items": {"$ref": "#/$defs/point"}, "minItems": 1}
    elif spec.type == "rgb":
        channel = {"type": "integer", "minimum": 0, "maximum": 255}
        out = {"type": "array", "items": channel, "minItems": 3, "maxItems": 3}
    elif spec.type == "vector":
        out = {"type": "array", "items": {"$ref": "#/$defs/finite_number"}}
        if spec.length_of:
            spec = replace(spec, description=f"{spec.description} ({spec.length_of} items)")
    elif spec.type == "section":
        out = {"$ref": f"#/$defs/{spec.section}"}
    else:  # sections
        out = {"type": "array", "items": {"$ref": f"#/$defs/{spec.section}"}}
    if spec.minimum is not None:
        out["minimum"] = spec.minimum
    if spec.maximum is not None:
        out["maximum"] = spec.maximum
    if spec.nullable:
        out = {"anyOf": [out, {"type": "null"}]}
    out["description"] = _describe(spec)
    if not spec.required and spec.default is not None:
        out["default"] = _json_default(spec.default)
    return out


def _object_schema(fields: tuple[FieldSpec, ...], description: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {"type": "object"}
    if description:
        out["description"] = description
    out["properties"] = {spec.name: _field_schema(spec) for spec in fields}
    required = [spec.name for spec in fields if spec.required]
    if required:
        out["required"] = required
    out["additionalProperties"] = False
    return out


def _obstacle_schema() -> dict[str, Any]:
    """Any obstacle: ``kind`` picks the class schema (which size keys are allowed, and their defaults)."""
    return {
        "type": "object",
        "description": "An obstacle; its kind decides which size keys it takes.",
        "required": ["kind"],
        "properties": {"kind": {"enum": list(OBSTACLE_KINDS)}},
        "allOf": [
            {
                "if": {"properties": {"kind": {"const": kind}}, "required": ["kind"]},
                "then": {"$ref": f"#/$defs/obstacle_{kind}"},
            }
            for kind in OBSTACLE_KINDS
        ],
    }


def scenario_json_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a scenario file, generated from :data:`SECTIONS`."""
    defs: dict[str, Any] = {"finite_number": dict(_FINITE), "point": dict(_POINT)}
    defs["point"]["description"] = "[x, y] in metres."
    defs["arena"] = _object_schema(SECTIONS["arena"], "A rectangular floor; all coordinates are metres.")
    defs["motion"] = _object_schema(
        SECTIONS["motion"],
        "Piecewise-linear motion from the obstacle's own position through the waypoints (per-leg speeds, stops).",
    )
    defs["swarm"] = _object_schema(SECTIONS["swarm"], "One leader plus num_followers followers.")
    defs["obstacle"] = _obstacle_schema()
    for kind in OBSTACLE_KINDS:
        softness = "soft" if kind in SOFT_KINDS else "hard"
        defs[f"obstacle_{kind}"] = _object_schema(section_fields("obstacle", kind), f"A {kind} ({softness}).")
    root = _object_schema(SECTIONS["scenario"])
    return {
        "$schema": JSON_SCHEMA_DIALECT,
        "title": "impedance_diffusion scenario",
        "description": (
            "A scenario file (YAML): arena, obstacles, start, goal and swarm. Coordinates in metres on the floor "
            "plane, angles counter-clockwise from +x. Cross-field rules (footprints inside the arena, start and "
            "goal clear of obstacles, unique names, one angle per follower) are checked by the loader."
        ),
        **root,
        "$defs": defs,
    }


def index_json_schema() -> dict[str, Any]:
    """The JSON Schema of a scenario folder's ``index.yaml`` (the list of configurations of a campaign)."""
    entry = {
        "type": "object",
        "required": ["file", "type"],
        "properties": {
            "file": {
                "type": "string",
                "pattern": r"\.ya?ml$",
                "description": "Scenario file beside the index.",
            },
            "type": {"type": "string", "description": "Scenario type the results are grouped by (e.g. E1)."},
            "dynamic": {"type": "boolean", "description": "Whether any obstacle moves."},
            "astar_length_m": {
                "type": "number",
                "exclusiveMinimum": 0,
                "description": "Reference A* path length. Unit: m.",
            },
        },
        "additionalProperties": False,
    }
    return {
        "$schema": JSON_SCHEMA_DIALECT,
        "title": "impedance_diffusion scenario index",
        "type": "object",
        "required": ["configurations"],
        "properties": {"configurations": {"type": "array", "items": entry, "minItems": 1}},
        "additionalProperties": False,
    }


def scenario_json_schema_text() -> str:
    """:func:`scenario_json_schema` as indented JSON text (fields in table order), newline-terminated."""
    return json.dumps(scenario_json_schema(), indent=2) + "\n"


# -- Markdown tables for docs/scenario-format.md ------------------------------------------------------------

_TYPE_TEXT = {
    "number": "number",
    "integer": "integer",
    "string": "string",
    "boolean": "true / false",
    "point": "[x, y]",
    "points": "list of [x, y]",
    "rgb": "[r, g, b]",
    "vector": "list of numbers",
    "section": "mapping",
    "sections": "list of mappings",
}


def _default_text(spec: FieldSpec) -> str:
    if spec.required:
        return "required"
    if spec.default_text:
        return spec.default_text
    return json.dumps(_json_default(spec.default))


def _range_text(spec: FieldSpec) -> str:
    parts = []
    if spec.type in ("number", "point", "points", "vector"):
        parts.append("finite")
    if spec.positive:
        parts.append("> 0")
    if spec.minimum is not None:
        parts.append(f">= {spec.minimum:g}")
    if spec.maximum is not None:
        parts.append(f"<= {spec.maximum:g}")
    if spec.choices is not None:
        parts.append(", ".join(f"`{c}`" for c in spec.choices))
    if spec.type == "rgb":
        parts.append("integers 0-255")
    if spec.type == "points":
        parts.append("at least one")
    if spec.length_of:
        parts.append(f"{spec.length_of} items")
    if spec.nullable:
        parts.append("`null` = default")
    return ", ".join(parts) or "-"


def field_table_markdown(section: str) -> str:
    """The Markdown table of ``section``'s keys (type, unit, default, range, description), as in the docs."""
    lines = [
        "| key | type | unit | default | range / choices | meaning |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for spec in SECTIONS[section]:
        lines.append(
            f"| `{spec.name}` | {_TYPE_TEXT[spec.type]} | {spec.unit or '-'} | {_default_text(spec)} "
            f"| {_range_text(spec)} | {spec.description} |"
        )
    return "\n".join(lines)


def size_table_markdown() -> str:
    """The Markdown table of size keys (metres, > 0) with each class's default; ``-`` where a class has none."""
    header = "| key | " + " | ".join(f"`{k}`" for k in OBSTACLE_KINDS) + " | meaning |"
    lines = [header, "| --- |" + " --- |" * (len(OBSTACLE_KINDS) + 1)]
    for key, spec in SIZE_FIELDS.items():
        cells = [f"{DEFAULT_SIZES_M[k][key]:g}" if key in DEFAULT_SIZES_M[k] else "-" for k in OBSTACLE_KINDS]
        lines.append(f"| `{key}` | " + " | ".join(cells) + f" | {spec.description} |")
    return "\n".join(lines)
