"""Small helpers that read untrusted mappings (YAML, JSON) field by field with precise errors.

Every error names the source (file), the dotted field path and the bad value; see
:func:`impedance_diffusion.errors.field_error`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from impedance_diffusion.errors import field_error
from impedance_diffusion.validation import check_non_negative, check_positive


class _Missing:
    def __repr__(self) -> str:
        return "MISSING"


#: Default of a key that must be given.
MISSING: Any = _Missing()


def join_path(parent: str, key: str | int) -> str:
    """``join_path("obstacles", 2) == "obstacles[2]"``, ``join_path("arena", "width_m") == "arena.width_m"``."""
    if isinstance(key, int):
        return f"{parent}[{key}]"
    return f"{parent}.{key}" if parent else key


def require_mapping(value: Any, source: str, path: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise field_error(source, path or "<root>", value, "expected a mapping")
    return value


def check_keys(
    mapping: Mapping[str, Any], source: str, path: str, allowed: set[str], required: set[str] = frozenset()
) -> None:
    """Reject unknown keys and report the first missing required key."""
    for key in mapping:
        if key not in allowed:
            raise field_error(
                source, join_path(path, str(key)), mapping[key], f"unknown key (allowed: {sorted(allowed)})"
            )
    for key in sorted(required):
        if key not in mapping:
            raise field_error(source, join_path(path, key), None, "required key is missing")


def _present(mapping: Mapping[str, Any], key: str, source: str, field: str, default: Any) -> bool:
    """Whether ``key`` is given; a missing key without a default is an error."""
    if key in mapping:
        return True
    if default is MISSING:
        raise field_error(source, field, None, "required key is missing")
    return False


def _check_range(
    value: float,
    source: str,
    field: str,
    minimum: float | None,
    maximum: float | None,
    positive: bool = False,
) -> None:
    """Bounds of an already type-checked, finite number (the shared helpers also reject NaN and inf)."""
    if positive:
        check_positive(source, field, value)
    if minimum == 0:
        check_non_negative(source, field, value)
    elif minimum is not None and not value >= minimum:
        raise field_error(source, field, value, f"must be >= {minimum}")
    if maximum is not None and not value <= maximum:
        raise field_error(source, field, value, f"must be <= {maximum}")


def read_float(
    mapping: Mapping[str, Any],
    key: str,
    source: str,
    path: str,
    default: Any = MISSING,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    positive: bool = False,
) -> float:
    """Read a finite real number; ``positive`` rejects zero and negatives."""
    field = join_path(path, key)
    if not _present(mapping, key, source, field, default):
        return default
    value = mapping[key]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise field_error(source, field, value, "expected a number")
    value = float(value)
    if not math.isfinite(value):
        raise field_error(source, field, value, "must be finite (no NaN or inf)")
    _check_range(value, source, field, minimum, maximum, positive)
    return value


def read_int(
    mapping: Mapping[str, Any],
    key: str,
    source: str,
    path: str,
    default: Any = MISSING,
    *,
    minimum: int | None = None,
    maximum: int | None = None,
) -> int:
    """Read an integer (booleans are rejected)."""
    field = join_path(path, key)
    if not _present(mapping, key, source, field, default):
        return default
    value = mapping[key]
    if isinstance(value, bool) or not isinstance(value, int):
        raise field_error(source, field, value, "expected an integer")
    _check_range(value, source, field, minimum, maximum)
    return value


def read_str(
    mapping: Mapping[str, Any],
    key: str,
    source: str,
    path: str,
    default: Any = MISSING,
    *,
    choices: tuple[str, ...] | None = None,
) -> str:
    """Read a string, optionally one of ``choices``."""
    field = join_path(path, key)
    if not _present(mapping, key, source, field, default):
        return default
    value = mapping[key]
    if not isinstance(value, str):
        raise field_error(source, field, value, "expected a string")
    if choices is not None and value not in choices:
        raise field_error(source, field, value, f"must be one of {list(choices)}")
    return value


def read_bool(mapping: Mapping[str, Any], key: str, source: str, path: str, default: Any = MISSING) -> bool:
    """Read ``true`` or ``false``."""
    field = join_path(path, key)
    if not _present(mapping, key, source, field, default):
        return default
    value = mapping[key]
    if not isinstance(value, bool):
        raise field_error(source, field, value, "expected true or false")
    return value


def read_vector(value: Any, source: str, field: str, length: int) -> tuple[float, ...]:
    """Read a list of ``length`` finite numbers."""
    if not isinstance(value, list | tuple) or len(value) != length:
        raise field_error(source, field, value, f"expected a list of {length} numbers")
    for item in value:
        if isinstance(item, bool) or not isinstance(item, int | float) or not math.isfinite(float(item)):
            raise field_error(source, field, value, f"expected {length} finite numbers")
    return tuple(float(item) for item in value)


def read_point(
    mapping: Mapping[str, Any], key: str, source: str, path: str, default: Any = MISSING
) -> tuple[float, float]:
    """Read ``[x, y]``."""
    field = join_path(path, key)
    if not _present(mapping, key, source, field, default):
        return default
    x, y = read_vector(mapping[key], source, field, 2)
    return x, y
