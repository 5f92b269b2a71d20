"""Validation helpers for the frozen configs of the execution layer (control, simulator, safety, flight).

Each helper raises :class:`~impedance_diffusion.errors.ConfigError` naming the config, the field and the
value.
"""

from __future__ import annotations

import math
from typing import Any

from impedance_diffusion.errors import field_error


def _as_float(source: str, name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise field_error(source, name, value, "must be a number")
    v = float(value)
    if not math.isfinite(v):
        raise field_error(source, name, value, "must be finite")
    return v


def check_positive(source: str, name: str, value: Any) -> float:
    """``value`` as a float, finite and > 0."""
    v = _as_float(source, name, value)
    if v <= 0.0:
        raise field_error(source, name, value, "must be > 0")
    return v


def check_non_negative(source: str, name: str, value: Any) -> float:
    """``value`` as a float, finite and >= 0."""
    v = _as_float(source, name, value)
    if v < 0.0:
        raise field_error(source, name, value, "must be >= 0")
    return v


def check_range(source: str, name: str, value: Any, low: float, high: float) -> float:
    """``value`` as a float in the closed interval ``[low, high]``."""
    v = _as_float(source, name, value)
    if v < low or v > high:
        raise field_error(source, name, value, f"must be in [{low}, {high}]")
    return v


def check_int(source: str, name: str, value: Any, minimum: int, maximum: int | None = None) -> int:
    """``value`` as an int in ``[minimum, maximum]`` (no upper bound when ``maximum`` is None)."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise field_error(source, name, value, "must be an integer")
    if value < minimum or (maximum is not None and value > maximum):
        bound = f">= {minimum}" if maximum is None else f"in [{minimum}, {maximum}]"
        raise field_error(source, name, value, f"must be {bound}")
    return int(value)


def check_choice(source: str, name: str, value: Any, choices: tuple[str, ...]) -> str:
    """``value`` as one of ``choices``."""
    if value not in choices:
        raise field_error(source, name, value, f"must be one of {', '.join(choices)}")
    return str(value)


def check_bool(source: str, name: str, value: Any) -> bool:
    """``value`` as a bool (no truthy numbers or strings)."""
    if not isinstance(value, bool):
        raise field_error(source, name, value, "must be true or false")
    return value


def set_checked(obj: object, name: str, value: Any) -> None:
    """Store a normalised value on a frozen dataclass from its ``__post_init__``."""
    object.__setattr__(obj, name, value)
