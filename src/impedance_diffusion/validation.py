"""Validation helpers shared by every frozen config of the package, and its dict <-> config conversion.

Each ``check_*`` helper returns the normalised value (a ``float``, ``int``, ``str``, ``bool`` or ``tuple``)
or raises an error whose one-line message names the source (a config class or a file), the field and the
bad value (see :func:`~impedance_diffusion.errors.field_message`). Numbers are strict: a ``bool`` is never a
number, NaN and +/-inf fail every numeric check, an integer too large for a float fails the float checks and
one outside the signed 64-bit range fails :func:`check_int`. The error class is
:class:`~impedance_diffusion.errors.ConfigError` unless ``error`` names another
:class:`~impedance_diffusion.errors.ImpedanceDiffusionError` (e.g. ``InputError`` for call arguments).

A frozen dataclass stores a normalised value from its ``__post_init__`` with :func:`set_checked`;
:func:`config_from_dict` builds one from a JSON/YAML mapping and :func:`config_to_dict` turns one back into a
JSON-ready mapping (:class:`DictConfigMixin` adds both as ``from_dict``/``to_dict`` methods).
"""

from __future__ import annotations

import dataclasses
import difflib
import enum
import math
import numbers
import types
import typing
from collections.abc import Callable, Mapping
from pathlib import PurePath
from typing import Any, Self, TypeVar

from impedance_diffusion.errors import ConfigError, ImpedanceDiffusionError, field_message

T = TypeVar("T")
ErrorType = type[ImpedanceDiffusionError]

INT64_MAX = 2**63 - 1
"""Largest integer :func:`check_int` accepts (seeds and counts must fit a signed 64-bit integer)."""
INT64_MIN = -(2**63)


def _fail(error: ErrorType, source: str, name: str, value: Any, reason: str) -> ImpedanceDiffusionError:
    return error(field_message(source, name, value, reason))


def _is_number(value: Any) -> bool:
    # numpy's bool_ is not a numbers.Real, Python's bool is: exclude it explicitly
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


# --- numbers ---------------------------------------------------------------------------------------------


def check_finite(source: str, name: str, value: Any, *, error: ErrorType = ConfigError) -> float:
    """``value`` as a finite float (ints and numpy scalars accepted; bools, NaN and +/-inf rejected)."""
    if not _is_number(value):
        raise _fail(error, source, name, value, "must be a number")
    try:
        v = float(value)
    except (OverflowError, ValueError):
        raise _fail(error, source, name, value, "must be finite") from None
    if not math.isfinite(v):
        raise _fail(error, source, name, value, "must be finite")
    return v


def check_positive(source: str, name: str, value: Any, *, error: ErrorType = ConfigError) -> float:
    """``value`` as a float, finite and > 0."""
    v = check_finite(source, name, value, error=error)
    if v <= 0.0:
        raise _fail(error, source, name, value, "must be > 0")
    return v


def check_non_negative(source: str, name: str, value: Any, *, error: ErrorType = ConfigError) -> float:
    """``value`` as a float, finite and >= 0."""
    v = check_finite(source, name, value, error=error)
    if v < 0.0:
        raise _fail(error, source, name, value, "must be >= 0")
    return v


def _bound_text(low: float | None, high: float | None, low_open: bool, high_open: bool) -> str:
    if low is not None and high is not None:
        return f"must be in {'(' if low_open else '['}{low}, {high}{')' if high_open else ']'}"
    if low is not None:
        return f"must be {'>' if low_open else '>='} {low}"
    return f"must be {'<' if high_open else '<='} {high}"


def check_range(
    source: str,
    name: str,
    value: Any,
    low: float | None,
    high: float | None,
    *,
    low_open: bool = False,
    high_open: bool = False,
    error: ErrorType = ConfigError,
) -> float:
    """``value`` as a finite float between ``low`` and ``high``.

    Args:
        source: the config class or file the value comes from.
        name: the field (dotted path for nested values).
        value: the value to check.
        low: lower bound; None for none.
        high: upper bound; None for none.
        low_open: exclude ``low`` itself (``(low, ...``).
        high_open: exclude ``high`` itself (``..., high)``).
        error: the error class to raise.

    Returns:
        ``float(value)``.
    """
    v = check_finite(source, name, value, error=error)
    too_low = low is not None and (v <= low if low_open else v < low)
    too_high = high is not None and (v >= high if high_open else v > high)
    if too_low or too_high:
        raise _fail(error, source, name, value, _bound_text(low, high, low_open, high_open))
    return v


def check_int(
    source: str,
    name: str,
    value: Any,
    minimum: int | None,
    maximum: int | None = None,
    *,
    error: ErrorType = ConfigError,
) -> int:
    """``value`` as an int in ``[minimum, maximum]`` (a bound of None: only the signed 64-bit range).

    Bools and floats (even ``2.0``) are rejected; numpy integers are accepted.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise _fail(error, source, name, value, "must be an integer")
    v = int(value)
    if (minimum is not None and v < minimum) or (maximum is not None and v > maximum):
        if maximum is None:
            reason = f"must be >= {minimum}"
        elif minimum is None:
            reason = f"must be <= {maximum}"
        else:
            reason = f"must be in [{minimum}, {maximum}]"
        raise _fail(error, source, name, value, reason)
    if not INT64_MIN <= v <= INT64_MAX:
        raise _fail(error, source, name, value, "must fit in a signed 64-bit integer")
    return v


# --- other scalars ---------------------------------------------------------------------------------------


def check_choice(
    source: str, name: str, value: Any, choices: tuple[str, ...], *, error: ErrorType = ConfigError
) -> str:
    """``value`` as one of the strings ``choices``."""
    if not isinstance(value, str) or value not in choices:
        raise _fail(error, source, name, value, f"must be one of {', '.join(choices)}")
    return value


def check_bool(source: str, name: str, value: Any, *, error: ErrorType = ConfigError) -> bool:
    """``value`` as a bool (no truthy numbers or strings)."""
    if not isinstance(value, bool):
        raise _fail(error, source, name, value, "must be true or false")
    return value


def check_str(source: str, name: str, value: Any, *, error: ErrorType = ConfigError) -> str:
    """``value`` as a non-blank string."""
    if not isinstance(value, str) or not value.strip():
        raise _fail(error, source, name, value, "must be a non-empty string")
    return value


def check_instance(source: str, name: str, value: Any, kind: type[T], *, error: ErrorType = ConfigError) -> T:
    """``value`` itself when it is a ``kind`` (e.g. a nested config), else an error naming the type."""
    if not isinstance(value, kind):
        raise _fail(error, source, name, value, f"must be a {kind.__name__}")
    return value


# --- combinators -----------------------------------------------------------------------------------------


def check_optional(
    check: Callable[..., T], source: str, name: str, value: Any, *args: Any, **kwargs: Any
) -> T | None:
    """None when ``value`` is None, else ``check(source, name, value, *args, **kwargs)``.

    Example: ``check_optional(check_int, src, "max_steps", self.max_steps, 1)``.
    """
    if value is None:
        return None
    return check(source, name, value, *args, **kwargs)


def check_tuple(
    check: Callable[..., T],
    source: str,
    name: str,
    value: Any,
    *args: Any,
    length: int | None = None,
    min_length: int = 1,
    error: ErrorType = ConfigError,
    **kwargs: Any,
) -> tuple[T, ...]:
    """``value`` (a tuple or list) as a tuple whose items each pass ``check(source, f"{name}[i]", item, ...)``.

    Args:
        check: the per-item check (e.g. :func:`check_int`); ``*args``/``**kwargs`` are passed on to it.
        source: the config class or file the value comes from.
        name: the field.
        value: the value to check.
        length: the exact number of items, or None.
        min_length: the smallest number of items when ``length`` is None.
        error: the error class to raise (also passed on to ``check``).

    Returns:
        The checked items as a tuple.
    """
    if isinstance(value, str | bytes) or not isinstance(value, tuple | list):
        raise _fail(error, source, name, value, "must be a list")
    if length is not None and len(value) != length:
        raise _fail(error, source, name, value, f"must have {length} items")
    if length is None and len(value) < min_length:
        raise _fail(error, source, name, value, f"must have at least {min_length} item(s)")
    return tuple(
        check(source, f"{name}[{i}]", item, *args, error=error, **kwargs) for i, item in enumerate(value)
    )


def set_checked(obj: object, name: str, value: Any) -> None:
    """Store a normalised value on a frozen dataclass from its ``__post_init__``."""
    object.__setattr__(obj, name, value)


def check_fields(
    obj: object, check: Callable[..., Any], names: tuple[str, ...], *args: Any, **kwargs: Any
) -> None:
    """Check the fields ``names`` of the frozen dataclass ``obj`` and store the normalised values.

    The source named in errors is the class name. Example, in ``__post_init__``:
    ``check_fields(self, check_positive, ("mass_kg", "stiffness_n_per_m"))``.

    Args:
        obj: the dataclass instance (from its ``__post_init__``).
        check: a ``check_*`` helper; called as ``check(type(obj).__name__, name, value, *args, **kwargs)``.
        names: the fields to check.
        *args: passed on to ``check`` (e.g. the bounds of :func:`check_range`).
        **kwargs: passed on to ``check``.
    """
    source = type(obj).__name__
    for name in names:
        set_checked(obj, name, check(source, name, getattr(obj, name), *args, **kwargs))


# --- dict <-> config -------------------------------------------------------------------------------------


def _hint_members(hint: Any) -> tuple[Any, ...]:
    """The members of a union hint (``X | None`` -> ``(X, NoneType)``), else ``(hint,)``."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return typing.get_args(hint)
    return (hint,)


def _convert(hint: Any, value: Any, source: str, path: str) -> Any:
    """Turn a JSON/YAML value into what a field of type ``hint`` holds (nested configs, tuples)."""
    members = _hint_members(hint)
    if isinstance(value, Mapping):
        for member in members:
            if dataclasses.is_dataclass(member) and isinstance(member, type):
                return _from_mapping(member, value, source, f"{path}.")
        return value
    if isinstance(value, list | tuple):
        for member in members:
            if typing.get_origin(member) is tuple:
                args = typing.get_args(member)
                if len(args) == 2 and args[1] is Ellipsis:
                    item_hints = [args[0]] * len(value)
                elif len(args) == len(value):
                    item_hints = list(args)
                else:
                    item_hints = [Any] * len(value)
                return tuple(
                    _convert(h, v, source, f"{path}[{i}]")
                    for i, (h, v) in enumerate(zip(item_hints, value, strict=True))
                )
        # configs are frozen: a list with no tuple hint still becomes a tuple
        return tuple(_convert(Any, v, source, f"{path}[{i}]") for i, v in enumerate(value))
    if isinstance(value, str):
        for member in members:
            if isinstance(member, type) and issubclass(member, PurePath):
                return member(value)
    return value


def _type_hints(cls: type) -> dict[str, Any]:
    try:
        return typing.get_type_hints(cls)
    except (NameError, TypeError):  # a hint that only exists for type checkers
        return {}


def _from_mapping(cls: type[T], data: Any, source: str, prefix: str) -> T:
    if not isinstance(data, Mapping):
        raise _fail(ConfigError, source, prefix.rstrip(".") or cls.__name__, data, "must be a mapping")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    for key in data:
        if key not in fields:
            close = difflib.get_close_matches(str(key), list(fields), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise _fail(
                ConfigError, source, f"{prefix}{key}", data[key], f"unknown field of {cls.__name__}{hint}"
            )
    for name, f in fields.items():
        missing = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        if missing and name not in data:
            raise _fail(
                ConfigError, source, f"{prefix}{name}", None, f"required field of {cls.__name__} is missing"
            )
    hints = _type_hints(cls)
    kwargs = {
        key: _convert(hints.get(key, Any), value, source, f"{prefix}{key}") for key, value in data.items()
    }
    return cls(**kwargs)


def config_from_dict(cls: type[T], data: Mapping[str, Any], source: str | None = None) -> T:
    """Build the frozen dataclass ``cls`` from a mapping (the inverse of :func:`config_to_dict`).

    Lists become tuples (recursively, following the field's type hint), strings become paths for ``Path``
    fields; a mapping given for a field whose type is a dataclass (or ``DataclassType | None``) is built into
    it the same way. Fields left out keep
    their defaults. Validation is the dataclass's own (``__post_init__``).

    Args:
        cls: the dataclass type.
        data: field name -> value, e.g. from ``json.load``/``yaml.safe_load``.
        source: origin named in errors (a file path); defaults to the class name.

    Returns:
        The config.

    Raises:
        ConfigError: ``data`` is not a mapping, has an unknown key (the message names the dotted key) or
            lacks a required field, or a value fails the config's own checks (prefixed with ``source``).
    """
    src = cls.__name__ if source is None else source
    try:
        return _from_mapping(cls, data, src, "")
    except ConfigError as exc:
        message = str(exc)
        if message.startswith(f"{src}:"):
            raise
        raise ConfigError(f"{src}: {message}") from None


def config_to_dict(obj: Any) -> Any:
    """A JSON-ready copy of a dataclass (recursively): tuples -> lists, paths -> str, enums -> values.

    Every field is included (also ``repr=False`` ones). numpy scalars and arrays become Python numbers and
    lists; other values are returned as they are.
    """
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: config_to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, Mapping):
        return {str(k): config_to_dict(v) for k, v in obj.items()}
    if isinstance(obj, tuple | list | set | frozenset):
        items = sorted(obj) if isinstance(obj, set | frozenset) else obj
        return [config_to_dict(v) for v in items]
    if isinstance(obj, enum.Enum):
        return config_to_dict(obj.value)
    if isinstance(obj, PurePath):
        return str(obj)
    if hasattr(obj, "tolist") and type(obj).__module__ == "numpy":
        return obj.tolist()
    return obj


class DictConfigMixin:
    """``to_dict``/``from_dict`` for a frozen config dataclass, via :func:`config_to_dict`/:func:`config_from_dict`.

    Usage: ``@dataclass(frozen=True) class MyConfig(DictConfigMixin): ...``.
    """

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (tuples become lists, nested configs mappings)."""
        return config_to_dict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str | None = None) -> Self:
        """Build from :meth:`to_dict` output (or a JSON/YAML mapping); unknown fields raise ConfigError.

        Args:
            data: field name -> value; fields left out keep their defaults.
            source: origin named in errors (a file path); defaults to the class name.
        """
        return config_from_dict(cls, data, source)
