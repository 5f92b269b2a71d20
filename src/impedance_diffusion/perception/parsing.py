"""Tolerant parsers of VLM output: Molmo pointing tags and JSON answers.

Free-text descriptions are split into object phrases by
:func:`impedance_diffusion.text.split_object_phrases`.

Nothing here raises on malformed model output: what cannot be read is skipped (and logged at debug level),
so a reader returns whatever it could understand and keeps the rest in ``free_text``.

Molmo points at objects with tags whose coordinates are percent of the image size::

    <point x="61.5" y="40.6" alt="chair">chair</point>
    <points x1="10.0" y1="20.0" x2="30.5" y2="22.0" alt="cylinders">cylinders</points>
"""

from __future__ import annotations

import json
import logging
import math
import re
from dataclasses import dataclass
from typing import Any

from impedance_diffusion.perception.base import DetectedObject, percent_to_pixel

logger = logging.getLogger(__name__)

# A pointing tag: opening tag with attributes, then optionally a label and a closing tag.
_TAG_RE = re.compile(
    r"<\s*(?P<tag>points?)\b(?P<attrs>[^<>]*?)/?\s*>(?:(?P<label>[^<]*)<\s*/\s*points?\s*>)?",
    re.IGNORECASE,
)
_ATTR_RE = re.compile(
    r"""(?P<key>[A-Za-z_][\w-]*)\s*=\s*(?:"(?P<dq>[^"]*)"|'(?P<sq>[^']*)'|(?P<bare>[^\s"'>]+))"""
)
_COORD_KEY_RE = re.compile(r"^(?P<axis>[xy])(?P<index>\d*)$", re.IGNORECASE)
_MAX_JSON_STARTS = 200  # bracket positions tried per candidate text (bounds the work on junk input)
_FENCE_RE = re.compile(r"```(?:json|JSON)?\s*(?P<body>.*?)```", re.DOTALL)

_NAME_KEYS = ("name", "label", "class", "type", "object", "category", "obstacle", "class_text")
_LIST_KEYS = ("obstacles", "objects", "detections", "items", "points", "results")
_TEXT_KEYS = ("description", "summary", "scene", "text", "caption")


def _attrs(text: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for m in _ATTR_RE.finditer(text):
        value = m.group("dq") if m.group("dq") is not None else m.group("sq")
        out[m.group("key").lower()] = value if value is not None else m.group("bare")
    return out


def _to_float(value: Any) -> float | None:
    if isinstance(value, bool):
        return None
    try:
        number = float(str(value).strip().rstrip("%"))
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


def _in_percent_range(x: float, y: float) -> bool:
    return 0.0 <= x <= 100.0 and 0.0 <= y <= 100.0


def parse_molmo_points(text: str, width: int, height: int) -> list[DetectedObject]:
    """Read every ``<point>`` / ``<points>`` tag of a Molmo answer.

    Args:
        text: the model's answer.
        width: image width W in pixels.
        height: image height H in pixels.

    Returns:
        One :class:`DetectedObject` per point (a ``<points>`` tag gives several), positions converted from
        percent to ``(u, v)`` pixels. The label is the ``alt`` attribute, else the tag's inner text, else
        ``"object"``. Points with missing, non-numeric or out-of-range (outside 0..100) coordinates are
        skipped.
    """
    objects: list[DetectedObject] = []
    for match in _TAG_RE.finditer(text):
        attrs = _attrs(match.group("attrs") or "")
        label = (attrs.get("alt") or (match.group("label") or "")).strip() or "object"
        coords: dict[str, dict[str, float | None]] = {}
        for key, value in attrs.items():
            key_match = _COORD_KEY_RE.match(key)
            if key_match:
                index = key_match.group("index") or "0"
                coords.setdefault(index, {})[key_match.group("axis").lower()] = _to_float(value)
        for index in sorted(coords, key=int):
            x, y = coords[index].get("x"), coords[index].get("y")
            if x is None or y is None or not _in_percent_range(x, y):
                logger.debug("skipping point %s of %r: x=%r y=%r", index, match.group(0), x, y)
                continue
            u, v = percent_to_pixel(x, y, width, height)
            objects.append(DetectedObject(class_text=label, u_px=u, v_px=v))
    return objects


def strip_point_tags(text: str) -> str:
    """The answer with pointing tags replaced by their labels (for the free-text description)."""

    def _label(match: re.Match[str]) -> str:
        attrs = _attrs(match.group("attrs") or "")
        return (match.group("label") or attrs.get("alt") or "").strip()

    cleaned = _TAG_RE.sub(_label, text)
    cleaned = re.sub(r"<\s*/?\s*points?\b[^>]*>?", " ", cleaned, flags=re.IGNORECASE)  # stray fragments
    return " ".join(cleaned.split())


def extract_json(text: str) -> Any | None:
    """The first JSON object or array in ``text`` (fenced ```json blocks first), or None if there is none."""
    candidates = [m.group("body") for m in _FENCE_RE.finditer(text)] + [text]
    decoder = json.JSONDecoder()
    for candidate in candidates:
        starts = [i for i, char in enumerate(candidate) if char in "[{"][:_MAX_JSON_STARTS]
        for start in starts:
            try:
                value, _ = decoder.raw_decode(candidate[start:])
            except json.JSONDecodeError:
                continue
            if isinstance(value, dict | list):
                return value
    return None


def _name_of(item: dict[str, Any]) -> str | None:
    for key in _NAME_KEYS:
        value = item.get(key)
        if isinstance(value, str) and value.strip():
            return value.strip()
    return None


def _point_of(item: dict[str, Any]) -> tuple[float | None, float | None]:
    for key in ("point", "center", "centre", "position", "xy"):
        value = item.get(key)
        if isinstance(value, list | tuple) and len(value) == 2:
            return _to_float(value[0]), _to_float(value[1])
        if isinstance(value, dict):
            return _to_float(value.get("x")), _to_float(value.get("y"))
    return _to_float(item.get("x")), _to_float(item.get("y"))


def parse_json_objects(
    data: Any, width: int, height: int, coordinates: str = "percent"
) -> tuple[list[DetectedObject], list[str], str]:
    """Read obstacles from a JSON answer.

    Accepted shapes: a list of items, or a mapping with the list under ``obstacles`` / ``objects`` /
    ``detections`` / ``items`` / ``points`` / ``results`` and an optional ``description``. An item is a
    mapping with a name (``name`` / ``label`` / ``class`` / ``type`` / ...) and optionally a position
    (``x`` and ``y``, or ``point`` / ``center`` as ``[x, y]`` or ``{x, y}``), or a bare string naming the
    obstacle.

    Args:
        data: the parsed JSON value.
        width: image width W in pixels.
        height: image height H in pixels.
        coordinates: unit of the positions: ``"percent"`` (0..100 of the image size), ``"normalized"``
            (0..1) or ``"pixels"``.

    Returns:
        ``(objects, unplaced_names, description)``: the obstacles with a valid position, the names of those
        without one (or with an out-of-range position), and the description text ("" when absent).
    """
    if coordinates not in ("percent", "normalized", "pixels"):
        raise ValueError(f"coordinates must be percent, normalized or pixels, got {coordinates!r}")
    description = ""
    items: Any = data
    if isinstance(data, dict):
        description = next((data[k] for k in _TEXT_KEYS if isinstance(data.get(k), str)), "")
        items = next((data[k] for k in _LIST_KEYS if isinstance(data.get(k), list)), None)
        if items is None:
            items = [data] if _name_of(data) else []
    objects: list[DetectedObject] = []
    unplaced: list[str] = []
    for item in items if isinstance(items, list) else []:
        if isinstance(item, str) and item.strip():
            unplaced.append(item.strip())
            continue
        if not isinstance(item, dict) or (name := _name_of(item)) is None:
            logger.debug("skipping JSON item %r", item)
            continue
        x, y = _point_of(item)
        confidence = _to_float(item.get("confidence", item.get("score", 1.0)))
        confidence = 1.0 if confidence is None else min(max(confidence, 0.0), 1.0)
        if x is None or y is None:
            unplaced.append(name)
            continue
        if coordinates == "normalized":
            x, y = x * 100.0, y * 100.0
        if coordinates == "pixels":
            ok = -0.5 <= x <= width - 0.5 and -0.5 <= y <= height - 0.5
            u, v = x, y
        else:
            ok = _in_percent_range(x, y)
            u, v = percent_to_pixel(x, y, width, height)
        if not ok:
            logger.debug("position of %r out of the image: (%r, %r) %s", name, x, y, coordinates)
            unplaced.append(name)
            continue
        objects.append(DetectedObject(class_text=name, u_px=u, v_px=v, confidence=confidence))
    return objects, unplaced, description


@dataclass(frozen=True)
class VlmAnswer:
    """What could be read from one VLM answer.

    Attributes:
        objects: obstacles with image positions.
        free_text: the description in words (pointing tags replaced by their labels; for JSON answers the
            description plus the names of obstacles that came without a usable position).
    """

    objects: tuple[DetectedObject, ...]
    free_text: str


def parse_vlm_answer(text: str, width: int, height: int, coordinates: str = "percent") -> VlmAnswer:
    """Parse a VLM answer of any supported shape: JSON, Molmo pointing tags, or plain text.

    Args:
        text: the model's answer.
        width: image width W in pixels.
        height: image height H in pixels.
        coordinates: unit of JSON positions (see :func:`parse_json_objects`); pointing tags are in percent.
    """
    objects = parse_molmo_points(text, width, height)
    data = extract_json(text) if not objects else None
    if data is not None:
        json_objects, unplaced, description = parse_json_objects(data, width, height, coordinates)
        if json_objects or unplaced or description:
            parts = [description] if description else []
            parts.extend(unplaced)
            return VlmAnswer(objects=tuple(json_objects), free_text=", ".join(p.strip() for p in parts if p))
    return VlmAnswer(objects=tuple(objects), free_text=strip_point_tags(text))
