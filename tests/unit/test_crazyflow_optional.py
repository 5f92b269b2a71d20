"""The crazyflow backend is optional: the core imports, validates its config and fails in one line without it."""

from __future__ import annotations

import pytest

from impedance_diffusion.backends.crazyflow_backend import (
    CrazyflowBackend,
    CrazyflowConfig,
    crazyflow_available,
)
from impedance_diffusion.cli import main
from impedance_diffusion.errors import ConfigError
from impedance_diffusion.world.scenario_io import load_scenario
from tests.conftest import PAPER_SCENARIOS

E1 = str(PAPER_SCENARIOS / "e1_a.yaml")
missing = pytest.mark.skipif(crazyflow_available(), reason="crazyflow is installed here")


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"contacts": "bullet"}, "contacts"),
        ({"physics_rate_hz": 200, "attitude_control_rate_hz": 500}, "attitude_control_rate_hz"),
        ({"physics_rate_hz": 500.5}, "physics_rate_hz"),
        ({"drone_radius_m": 0.0}, "drone_radius_m"),
        ({"land_settle_s": -1.0}, "land_settle_s"),
        ({"controller_mass_from_model": 1}, "controller_mass_from_model"),
    ],
)
def test_config_errors_name_the_field_and_value(kwargs, field):
    with pytest.raises(ConfigError, match=f"CrazyflowConfig.*{field}"):
        CrazyflowConfig(**kwargs)


@missing
def test_without_the_extra_the_backend_is_one_config_error():
    with pytest.raises(ConfigError, match=r"\[crazyflow\]"):
        CrazyflowBackend(load_scenario(E1))


@missing
def test_without_the_extra_impdiff_fly_exits_2_in_one_line(tmp_path, capsys):
    args = ["fly", E1, "--backend", "crazyflow", "--planner", "astar", "--out", str(tmp_path / "out")]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "crazyflow" in err[0], err
