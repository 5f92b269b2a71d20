"""Both ``ParameterSource`` implementations provide every protocol member, with the behaviour the controller
relies on (a table answers by class; perception answers per obstacle)."""

from __future__ import annotations

import numpy as np
import pytest

from impedance_diffusion.control.controller import SwarmController
from impedance_diffusion.control.parameter_source import LinkLike, ParametersLike, ParameterSource
from impedance_diffusion.retrieval.parameters import ImpedanceParameters, LinkImpedance, ParameterTable
from impedance_diffusion.semantics.association import ObstacleAssignment, PerceivedParameters
from impedance_diffusion.world.obstacle_field import ObstacleField
from impedance_diffusion.world.scenario import Obstacle

TABLE = ParameterTable(
    {
        "cylinder": ImpedanceParameters(LinkImpedance(1, 7, 3), LinkImpedance(1, 9, 5), 0.5, 0.65, 0.3),
        "human": ImpedanceParameters(
            LinkImpedance(5, 1, 2), LinkImpedance(1, 16, 4), 0.55, 1.0, 0.5, soft=True
        ),
    }
)
OBSTACLES = (
    Obstacle("pole", "cylinder", 1.0, 1.0, radius_m=0.1),
    Obstacle("bob", "human", 2.0, 1.0, radius_m=0.25),
)
# perception saw the pole as a person and never saw bob
PERCEIVED = PerceivedParameters([ObstacleAssignment("pole", "human", TABLE["human"], 0, 0.05)], TABLE)
# what each source must answer for each obstacle of OBSTACLES, by obstacle name
EXPECTED = {
    "table": {"pole": TABLE["cylinder"], "bob": TABLE["human"]},
    "perceived": {"pole": TABLE["human"], "bob": TABLE.conservative},
}


def members(protocol: type) -> set[str]:
    """Public members a protocol declares."""
    return {name for name in vars(protocol) if not name.startswith("_")}


def as_source(source: ParameterSource) -> ParameterSource:
    """Typed identity: a type checker verifies that each implementation is a ``ParameterSource``."""
    return source


@pytest.fixture(params=["table", "perceived"])
def source(request) -> tuple[str, ParameterSource]:
    return request.param, as_source(TABLE if request.param == "table" else PERCEIVED)


def check_parameters(params: ParametersLike) -> None:
    for name in members(ParametersLike):
        value = getattr(params, name)
        if name in ("drone_drone", "drone_obstacle"):
            link: LinkLike = value
            assert all(getattr(link, m) > 0 for m in members(LinkLike)), (name, link)
        elif name == "soft":
            assert isinstance(value, bool)
        elif name in ("max_speed_near_m_s", "speed_limit_radius_m", "min_clearance_m"):
            assert value is None or (isinstance(value, float) and value > 0), (name, value)
        else:
            assert isinstance(value, float) and value > 0, (name, value)


def test_the_protocols_declare_what_the_controller_reads():
    assert members(ParameterSource) == {"for_class", "for_obstacle"}
    assert members(ParametersLike) == {
        "drone_drone",
        "drone_obstacle",
        "separation_distance_m",
        "obstacle_deflection_m",
        "global_path_tolerance_m",
        "soft",
        "max_speed_near_m_s",
        "speed_limit_radius_m",
        "min_clearance_m",
    }


def test_every_member_is_provided(source):
    _, impl = source
    for name in members(ParameterSource):
        assert callable(getattr(impl, name)), name
    for params in (impl.for_class("cylinder"), impl.for_obstacle("pole", "cylinder"), impl.for_class("dog")):
        check_parameters(params)


def test_for_class_answers_from_the_table_with_a_conservative_fallback(source):
    _, impl = source
    assert impl.for_class("cylinder") == TABLE["cylinder"]
    assert impl.for_class(" Human ") == TABLE["human"]
    assert impl.for_class("dog") == TABLE.conservative and impl.for_class("dog").soft


def test_for_obstacle_answers_by_class_or_by_perception(source):
    kind, impl = source
    for obstacle in OBSTACLES:
        assert impl.for_obstacle(obstacle.name, obstacle.kind) == EXPECTED[kind][obstacle.name]


def test_the_controller_takes_each_obstacle_s_parameters_from_for_obstacle(source):
    kind, impl = source
    controller = SwarmController(
        ObstacleField(OBSTACLES), np.array([[0.0, 0.0], [3.0, 0.0]]), impl, np.array([2.0, 4.0]), 1.0
    )
    expected = [EXPECTED[kind][o.name].obstacle_deflection_m for o in OBSTACLES]
    np.testing.assert_allclose(controller.table.deflection_m, expected)
