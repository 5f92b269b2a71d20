"""The shared config checks and the dict <-> config conversion."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from impedance_diffusion.errors import (
    MAX_VALUE_REPR_CHARS,
    ConfigError,
    InputError,
    field_error,
    short_repr,
)
from impedance_diffusion.validation import (
    INT64_MAX,
    DictConfigMixin,
    check_bool,
    check_choice,
    check_fields,
    check_finite,
    check_instance,
    check_int,
    check_non_negative,
    check_optional,
    check_positive,
    check_range,
    check_str,
    check_tuple,
    config_from_dict,
    config_to_dict,
    set_checked,
)

NOT_NUMBERS = [True, False, np.bool_(True), "1.0", None, [1.0], 1j]
NOT_FINITE = [math.nan, math.inf, -math.inf, np.float32("nan"), np.float64("-inf"), 10**400, -(10**5000)]
FLOAT_CHECKS = [
    lambda v: check_finite("Src", "x_m", v),
    lambda v: check_positive("Src", "x_m", v),
    lambda v: check_non_negative("Src", "x_m", v),
    lambda v: check_range("Src", "x_m", v, -1.0, 1.0),
    lambda v: check_range("Src", "x_m", v, None, None),
    lambda v: check_range("Src", "x_m", v, 0.0, None, low_open=True),
]


# --- numbers ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("check", FLOAT_CHECKS)
@pytest.mark.parametrize("value", NOT_NUMBERS)
def test_float_checks_reject_non_numbers_and_bools(check, value):
    with pytest.raises(ConfigError, match=r"^Src: field 'x_m' = .*: must be a number$"):
        check(value)


@pytest.mark.parametrize("check", FLOAT_CHECKS)
@pytest.mark.parametrize("value", NOT_FINITE, ids=short_repr)
def test_float_checks_reject_nan_inf_and_ints_beyond_float(check, value):
    with pytest.raises(ConfigError, match=r"^Src: field 'x_m' = .*: must be finite$"):
        check(value)


def test_float_checks_return_floats_and_accept_numpy_scalars():
    assert check_finite("S", "v", -3) == -3.0 and type(check_finite("S", "v", -3)) is float
    assert check_finite("S", "v", np.float32(0.5)) == 0.5
    assert check_positive("S", "v", np.int64(2)) == 2.0
    assert check_non_negative("S", "v", 0) == 0.0
    assert check_finite("S", "v", 10**300) == 1e300


@pytest.mark.parametrize(
    ("check", "value", "reason"),
    [
        (check_positive, 0.0, "must be > 0"),
        (check_positive, -1e-12, "must be > 0"),
        (check_non_negative, -0.5, "must be >= 0"),
    ],
)
def test_sign_checks(check, value, reason):
    with pytest.raises(ConfigError, match=f"{reason}$"):
        check("S", "v", value)


def test_range_bounds_open_closed_and_one_sided():
    assert check_range("S", "p", 0.0, 0.0, 1.0) == 0.0
    assert check_range("S", "p", 1, 0.0, 1.0) == 1.0
    with pytest.raises(ConfigError, match=r"must be in \[0.0, 1.0\]$"):
        check_range("S", "p", 1.5, 0.0, 1.0)
    with pytest.raises(ConfigError, match=r"must be in \(0.0, 1.0\)$"):
        check_range("S", "p", 0.0, 0.0, 1.0, low_open=True, high_open=True)
    with pytest.raises(ConfigError, match=r"must be in \[0.0, 1.0\)$"):
        check_range("S", "p", 1.0, 0.0, 1.0, high_open=True)
    with pytest.raises(ConfigError, match=r"must be >= 2$"):
        check_range("S", "p", 1.0, 2, None)
    with pytest.raises(ConfigError, match=r"must be <= 2$"):
        check_range("S", "p", 3.0, None, 2)
    assert check_range("S", "p", -1e300, None, None) == -1e300


def test_int_check():
    assert check_int("S", "n", 3, 1) == 3
    assert check_int("S", "n", np.int64(7), 0, 10) == 7 and type(check_int("S", "n", np.int64(7), 0)) is int
    assert check_int("S", "n", -5, None) == -5
    for bad in (True, 2.0, "3", None, math.nan):
        with pytest.raises(ConfigError, match="must be an integer"):
            check_int("S", "n", bad, 0)
    with pytest.raises(ConfigError, match=r"'n' = 0: must be >= 1$"):
        check_int("S", "n", 0, 1)
    with pytest.raises(ConfigError, match=r"must be in \[1, 8\]$"):
        check_int("S", "n", 9, 1, 8)
    with pytest.raises(ConfigError, match=r"must be <= 8$"):
        check_int("S", "n", 9, None, 8)


@pytest.mark.parametrize("huge", [INT64_MAX + 1, 10**30, -(2**63) - 1, 10**5000], ids=short_repr)
def test_int_check_rejects_ints_beyond_64_bits(huge):
    with pytest.raises(ConfigError, match="must fit in a signed 64-bit integer|must be >= 0"):
        check_int("S", "seed", huge, None if huge < 0 else 0)
    assert check_int("S", "seed", INT64_MAX, 0) == INT64_MAX


# --- other scalars and combinators -----------------------------------------------------------------------


def test_choice_bool_and_str():
    assert check_choice("S", "mode", "a", ("a", "b")) == "a"
    with pytest.raises(ConfigError, match="'mode' = 'c': must be one of a, b$"):
        check_choice("S", "mode", "c", ("a", "b"))
    with pytest.raises(ConfigError, match="must be one of"):
        check_choice("S", "mode", ["a"], ("a", "b"))
    assert check_bool("S", "flag", False) is False
    for bad in (0, 1, "true", None, np.bool_(True)):
        with pytest.raises(ConfigError, match="must be true or false"):
            check_bool("S", "flag", bad)
    assert check_str("S", "name", "x") == "x"
    for bad in ("", "  ", None, 3):
        with pytest.raises(ConfigError, match="must be a non-empty string"):
            check_str("S", "name", bad)


def test_optional_passes_none_and_checks_the_rest():
    assert check_optional(check_int, "S", "max_steps", None, 1) is None
    assert check_optional(check_range, "S", "f1", 0.5, 0.0, 1.0, low_open=True) == 0.5
    with pytest.raises(ConfigError, match="'max_steps' = 0"):
        check_optional(check_int, "S", "max_steps", 0, 1)
    with pytest.raises(ConfigError, match="must be finite"):
        check_optional(check_positive, "S", "t_s", math.inf)


def test_tuple_check_names_the_bad_item():
    assert check_tuple(check_int, "S", "widths", [8, 16], 1) == (8, 16)
    assert check_tuple(check_range, "S", "betas", (0.9, 0.99), 0.0, 1.0, length=2, high_open=True) == (
        0.9,
        0.99,
    )
    with pytest.raises(ConfigError, match=r"'widths\[1\]' = 0: must be >= 1$"):
        check_tuple(check_int, "S", "widths", (8, 0), 1)
    with pytest.raises(ConfigError, match=r"'betas\[0\]' = nan: must be finite$"):
        check_tuple(check_finite, "S", "betas", (math.nan, 0.5))
    with pytest.raises(ConfigError, match="must have 2 items"):
        check_tuple(check_finite, "S", "betas", (0.5,), length=2)
    with pytest.raises(ConfigError, match="at least 1 item"):
        check_tuple(check_int, "S", "widths", (), 1)
    for bad in ("ab", 3, None, {1: 2}):
        with pytest.raises(ConfigError, match="must be a list"):
            check_tuple(check_int, "S", "widths", bad, 1)


def test_error_class_can_be_chosen():
    with pytest.raises(InputError, match="'sigma_px' = -1"):
        check_positive("mask", "sigma_px", -1, error=InputError)
    with pytest.raises(InputError, match=r"'uv\[1\]'"):
        check_tuple(check_finite, "point", "uv", (0.0, math.inf), error=InputError)


def test_instance_check():
    inner = _Inner()
    assert check_instance("S", "inner", inner, _Inner) is inner
    with pytest.raises(ConfigError, match="'inner' = {'gain': 1}: must be a _Inner$"):
        check_instance("S", "inner", {"gain": 1}, _Inner)


@dataclass(frozen=True)
class _Gains:
    kp: float = 1
    kd: float = 2
    steps: int = 3


def test_check_fields_stores_normalised_values_and_names_the_class():
    gains = _Gains()
    check_fields(gains, check_positive, ("kp", "kd"))
    check_fields(gains, check_int, ("steps",), 1, 10)
    assert type(gains.kp) is float and gains.kd == 2.0 and gains.steps == 3
    with pytest.raises(ConfigError, match=r"^_Gains: field 'kd' = nan: must be finite$"):
        check_fields(_Gains(kd=math.nan), check_positive, ("kp", "kd"))
    with pytest.raises(ConfigError, match=r"^_Gains: field 'steps' = 30: must be in \[1, 10\]$"):
        check_fields(_Gains(steps=30), check_int, ("steps",), 1, 10)


# --- messages ----------------------------------------------------------------------------------------------


def test_messages_are_one_line_with_the_value_cut():
    with pytest.raises(ConfigError) as info:
        check_finite("cfg.yaml", "prompt", "x" * 10_000)
    message = str(info.value)
    assert message.startswith("cfg.yaml: field 'prompt' = 'xxx") and message.endswith("...: must be a number")
    assert len(message) < 140
    assert len(short_repr("y" * 500)) == MAX_VALUE_REPR_CHARS
    assert "\n" not in short_repr(np.zeros((3, 3)))
    assert short_repr(10**5000).startswith("<int of ")  # too long for repr() itself
    assert short_repr(1.5) == "1.5"
    assert str(field_error("s", "f", list(range(1000)), "bad")).endswith("...: bad")


# --- dict <-> config -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Inner(DictConfigMixin):
    gain: float = 1.0
    side_m: tuple[float, float] = (1.0, 2.0)

    def __post_init__(self) -> None:
        set_checked(self, "gain", check_positive("_Inner", "gain", self.gain))
        set_checked(self, "side_m", check_tuple(check_positive, "_Inner", "side_m", self.side_m, length=2))


@dataclass(frozen=True)
class _Outer(DictConfigMixin):
    name: str
    inner: _Inner = field(default_factory=_Inner)
    maybe: _Inner | None = None
    layers: tuple[_Inner, ...] = ()
    widths: tuple[int, ...] = (8, 16)
    out_dir: Path = Path("out")
    seed: int | None = None


def test_round_trip_through_json_with_nested_configs_and_tuples():
    cfg = _Outer(
        name="run",
        inner=_Inner(gain=2.5, side_m=(3.0, 4.0)),
        maybe=_Inner(),
        layers=(_Inner(gain=0.5), _Inner()),
        widths=(4, 8, 16),
        out_dir=Path("runs/a"),
        seed=3,
    )
    data = config_to_dict(cfg)
    assert data["inner"] == {"gain": 2.5, "side_m": [3.0, 4.0]} and data["out_dir"] == "runs/a"
    assert json.loads(json.dumps(data)) == data  # JSON-ready: lists, str, numbers only
    back = config_from_dict(_Outer, json.loads(json.dumps(data)), "cfg.json")
    assert isinstance(back.inner, _Inner) and isinstance(back.layers[0], _Inner)
    assert back.widths == (4, 8, 16) and back.inner.side_m == (3.0, 4.0)
    assert back == cfg and isinstance(back.out_dir, Path)
    assert _Outer.from_dict(cfg.to_dict()).to_dict() == data


def test_missing_fields_keep_defaults_and_required_ones_are_reported():
    cfg = config_from_dict(_Outer, {"name": "x", "inner": {"gain": 3}})
    assert cfg.inner == _Inner(gain=3.0) and cfg.maybe is None and cfg.widths == (8, 16)
    with pytest.raises(
        ConfigError, match="^cfg.json: field 'name' = None: required field of _Outer is missing$"
    ):
        config_from_dict(_Outer, {}, "cfg.json")


def test_unknown_keys_name_the_source_and_the_dotted_key():
    with pytest.raises(
        ConfigError, match=r"^cfg.json: field 'seeed' = 1: unknown field of _Outer \(did you mean 'seed'\?\)$"
    ):
        config_from_dict(_Outer, {"name": "x", "seeed": 1}, "cfg.json")
    with pytest.raises(
        ConfigError, match=r"^cfg.json: field 'inner.zzz' = 'q{20,}\.\.\.: unknown field of _Inner$"
    ) as info:
        config_from_dict(_Outer, {"name": "x", "inner": {"zzz": "q" * 100}}, "cfg.json")
    assert "\n" not in str(info.value)
    with pytest.raises(ConfigError, match=r"field 'layers\[1\].bad'"):
        config_from_dict(_Outer, {"name": "x", "layers": [{}, {"bad": 1}]}, "cfg.json")


def test_invalid_values_and_non_mappings():
    with pytest.raises(ConfigError, match=r"^cfg.json: _Inner: field 'gain' = nan: must be finite$"):
        config_from_dict(_Outer, {"name": "x", "inner": {"gain": math.nan}}, "cfg.json")
    with pytest.raises(ConfigError, match=r"^_Inner: field 'gain' = True: must be a number$"):
        _Inner.from_dict({"gain": True})
    with pytest.raises(ConfigError, match="must be a mapping"):
        config_from_dict(_Inner, [1, 2], "cfg.json")
    with pytest.raises(ConfigError, match=r"^cfg.json: _Inner: field 'side_m\[1\]' = -1"):
        config_from_dict(_Inner, {"side_m": [1, -1]}, "cfg.json")


def test_package_configs_round_trip():
    from impedance_diffusion.perception.detector_train import DetectorTrainConfig
    from impedance_diffusion.planning.diffusion.config import DiffusionModelConfig
    from impedance_diffusion.training.config import TrainRunConfig

    for cfg in (
        DetectorTrainConfig(stop_f1=None, max_wall_s=60),
        DiffusionModelConfig(attention_levels=(False, False, True, True)),
        TrainRunConfig(max_steps=5, adam_betas=(0.8, 0.9)),
    ):
        data = json.loads(json.dumps(cfg.to_dict()))
        assert type(cfg).from_dict(data) == cfg
    with pytest.raises(ConfigError, match=r"field 'data.augment.noise_std_maxx'"):
        DetectorTrainConfig.from_dict({"data": {"augment": {"noise_std_maxx": 1.0}}}, "run.json")
    with pytest.raises(ConfigError, match="'learning_rate' = inf"):
        TrainRunConfig(learning_rate=math.inf)
    with pytest.raises(ConfigError, match="'seed' = True"):
        DetectorTrainConfig(seed=True)
