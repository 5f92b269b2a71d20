"""The crazyflow backend (the ``[crazyflow]`` extra): the shared Backend suite, paper flights and contacts.

Marked ``crazyflow`` (``make test-crazyflow``); skipped when crazyflow is not installed. The shared suite of
``tests/unit/test_backend_conformance.py`` runs here against :class:`CrazyflowBackend` through this module's
``make_backend`` fixture, every test but the step-response one: the firmware's Mellinger controller
overshoots a 0.54 m step by its integral term and settles more slowly than the suite's first-order drones, so
:func:`test_step_response_is_the_firmware_controllers` checks its own bounds.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from impedance_diffusion.backends.base import Backend, CollisionReporter, GroundTruthSource
from impedance_diffusion.backends.crazyflow_backend import (
    CrazyflowBackend,
    CrazyflowConfig,
    crazyflow_available,
)
from impedance_diffusion.cli import main
from impedance_diffusion.flight.loop import FlightConfig, fly
from impedance_diffusion.planning.scenario_planning import ScenarioAStarPlanner, plan_on_scenario
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.world.scenario import Arena, Motion, Obstacle, Scenario, SwarmSettings
from impedance_diffusion.world.scenario_io import load_scenario
from tests.conftest import PAPER_SCENARIOS
from tests.unit import test_backend_conformance as suite

pytestmark = [
    pytest.mark.crazyflow,
    pytest.mark.skipif(not crazyflow_available(), reason="needs the [crazyflow] extra (make test-crazyflow)"),
    pytest.mark.skipif(
        os.environ.get("SCIPY_ARRAY_API") != "1",
        reason="needs SCIPY_ARRAY_API=1 (make test-crazyflow sets it)",
    ),
]

DT_S = 1 / 24
START_M = suite.START_M

# -- the shared Backend suite, run against crazyflow -----------------------------------------------------------
test_context_manager_returns_the_backend_and_closes_it = (
    suite.test_context_manager_returns_the_backend_and_closes_it
)
test_close_is_idempotent_and_a_closed_backend_refuses_to_fly = (
    suite.test_close_is_idempotent_and_a_closed_backend_refuses_to_fly
)
test_reset_places_drones_where_asked_and_rejects_bad_shapes = (
    suite.test_reset_places_drones_where_asked_and_rejects_bad_shapes
)
test_read_poses_shapes_finite_and_time_stamps_increase = (
    suite.test_read_poses_shapes_finite_and_time_stamps_increase
)
test_after_land_nothing_moves_up = suite.test_after_land_nothing_moves_up
test_obstacle_positions_are_none_or_one_centre_per_obstacle = (
    suite.test_obstacle_positions_are_none_or_one_centre_per_obstacle
)
test_safe_flight_lands_on_an_error_where_a_normal_flight_would_go_on = (
    suite.test_safe_flight_lands_on_an_error_where_a_normal_flight_would_go_on
)
test_fly_reaches_the_goal_on_every_backend = suite.test_fly_reaches_the_goal_on_every_backend


@pytest.fixture
def make_backend():
    """The shared suite's factory ``(num_drones, scenario) -> backend``, here crazyflow's."""

    def make(num_drones: int = 3, sc: Scenario | None = None) -> CrazyflowBackend:
        return CrazyflowBackend(sc or suite.scenario(), num_drones)

    return make


# -- crazyflow's own behaviour ---------------------------------------------------------------------------------
def test_protocols_and_hover_in_place():
    backend = CrazyflowBackend(suite.scenario())
    assert isinstance(backend, Backend) and isinstance(backend, CollisionReporter)
    assert isinstance(backend, GroundTruthSource) and backend.num_drones == 3
    backend.reset(START_M)
    readings = suite.fly_steps(backend, START_M, 48)  # two seconds of hover on its own setpoints
    drift = np.linalg.norm(readings[-1].pos_m - START_M, axis=1)
    assert drift.max() < 0.01  # hover thrust from the start: no sag, no drift
    assert backend.physics_steps == 1000 and backend.now_s() == pytest.approx(
        2.0
    )  # 500 Hz: 48 x 1/24 s = 2 s
    assert backend.collisions() == []


def test_step_response_is_the_firmware_controllers():
    backend = CrazyflowBackend(suite.scenario())
    backend.reset(START_M)
    target = START_M + [0.4, -0.3, 0.2]
    gap0 = np.linalg.norm(target - START_M, axis=1)
    gaps = np.array([np.linalg.norm(target - r.pos_m, axis=1) for r in suite.fly_steps(backend, target, 96)])
    assert (gaps[0] < gap0).all()
    assert (gaps[23] < 0.5 * gap0).all()  # half way there within a second
    assert (gaps[47] < 0.1 * gap0).all()  # within 10 % after two (the integral overshoots a few cm)
    assert (gaps[48:] < 0.1 * gap0).all() and (gaps.max(axis=0) <= 1.0 * gap0 + 1e-6).all()


def test_contacts_with_a_cylinder_both_ways():
    pole = Obstacle("pole", "cylinder", 1.6, 1.75, radius_m=0.1, height_m=2.0)
    sc = Scenario("pole", Arena(3.5, 3.5, 1.0), (pole,), (0.7, 1.75), (2.8, 1.75), SwarmSettings(0))
    start = np.array([[1.0, 1.75, 1.0]])
    through = np.array([[2.2, 1.75, 1.0]])  # straight through the pole
    onsets = {}
    for mode in ("geometric", "mujoco"):
        backend = CrazyflowBackend(sc, config=CrazyflowConfig(contacts=mode))
        backend.reset(start)
        trail = [r.pos_m[0] for r in suite.fly_steps(backend, through, 72)]
        events = backend.collisions()
        assert events, mode
        first = events[0]
        assert (first.drone, first.kind, first.other, first.obstacle_class) == (
            0,
            "obstacle",
            "pole",
            "cylinder",
        )
        assert first.penetration_m >= 0.0
        # the onset is where the body first touches the pole: surface distance < drone radius
        k = int(round(first.t_s / DT_S)) - 1
        touching = np.hypot(*(np.array(trail)[:, :2] - [1.6, 1.75]).T) < 0.1 + 0.05 + 1e-6
        first_touch = int(np.flatnonzero(touching)[0])
        assert abs(k - first_touch) <= 1, (mode, k, first_touch)
        onsets[mode] = first.t_s
    assert abs(onsets["geometric"] - onsets["mujoco"]) <= DT_S + 1e-9  # same pole, same flight


def test_drone_drone_and_moving_human_contacts():
    walker = Obstacle(
        "walker", "human", 1.5, 0.8, radius_m=0.25, motion=Motion(((1.5, 2.8),), 0.6, loop=False)
    )
    sc = Scenario("walk", Arena(3.5, 3.5, 1.0), (walker,), (0.7, 1.75), (2.8, 1.75), SwarmSettings(1))
    start = np.array([[1.5, 1.75, 1.0], [2.6, 1.75, 1.0]])
    meet = np.array([[2.05, 1.75, 1.0], [2.05, 1.75, 1.0]])  # drone 1 flies into drone 0's hover
    for mode in ("geometric", "mujoco"):
        backend = CrazyflowBackend(sc, config=CrazyflowConfig(contacts=mode))
        backend.reset(start)
        suite.fly_steps(backend, np.array([[1.5, 1.75, 1.0], [2.6, 1.75, 1.0]]), 48)  # the human walks in
        suite.fly_steps(backend, meet, 48)
        kinds = {(e.drone, e.kind, e.other) for e in backend.collisions()}
        assert (0, "obstacle", "walker") in kinds, (mode, kinds)
        assert (1, "obstacle", "walker") not in kinds
        assert (0, "drone", "1") in kinds, (mode, kinds)


def test_a_paper_scene_flies_to_the_goal_on_crazyflow():
    sc = load_scenario(PAPER_SCENARIOS / "e6_a.yaml")
    path = plan_on_scenario(ScenarioAStarPlanner(), sc).path_m
    config = FlightConfig(write_plots=False, write_animation=False, max_time_s=30.0)
    result = fly(sc, path, default_parameter_table(), config, backend=CrazyflowBackend(sc))
    m = result.metrics
    assert result.success, m["failure_reason"]
    assert m["collisions"] == 0 and min(m["follower_min_clearance_m"].values()) > 0.05
    assert np.hypot(*(result.log.pos_m[-1, 0, :2] - sc.goal_m)) <= config.controller.apf.goal_tolerance_m


def test_impdiff_fly_backend_crazyflow(tmp_path, capsys):
    out = tmp_path / "out"
    args = ["fly", str(PAPER_SCENARIOS / "e1_a.yaml"), "--backend", "crazyflow", "--planner", "astar"]
    code = main(args + ["--semantics", "table", "--no-animation", "--json", "--out", str(out)])
    metrics = json.loads((out / "metrics.json").read_text())
    assert code == 0 and metrics["success"] and metrics["collisions"] == 0
    assert json.loads(capsys.readouterr().out)["success"]  # nothing printed on stdout but the JSON


def test_config_errors_name_the_field():
    with pytest.raises(Exception, match="contacts"):
        CrazyflowConfig(contacts="bullet")
    with pytest.raises(Exception, match="attitude_control_rate_hz"):
        CrazyflowConfig(physics_rate_hz=200, attitude_control_rate_hz=500)
    with pytest.raises(Exception, match="drone"):
        CrazyflowBackend(suite.scenario(), config=CrazyflowConfig(drone="cf3"))
