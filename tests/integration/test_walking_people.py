"""Closed-loop flights among walking people: never touched, slow near people, cruise in open space."""

from __future__ import annotations

import numpy as np
import pytest

from impedance_diffusion.flight.loop import FlightConfig, fly
from impedance_diffusion.flight.metrics import distances_over_time
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.sim.simulator import SimulatedBackend
from impedance_diffusion.world.obstacle_field import ObstacleField
from impedance_diffusion.world.scenario import Arena, Motion, Obstacle, Scenario, SwarmSettings

ARENA = Arena(4.0, 6.0, 1.0)
PATH_Y_M = 3.0
CONFIG = FlightConfig(max_time_s=25.0, write_plots=False, write_animation=False)


def _scenario(obstacles: tuple[Obstacle, ...], name: str) -> Scenario:
    return Scenario(name, ARENA, obstacles, (0.5, PATH_Y_M), (3.5, PATH_Y_M), SwarmSettings(num_followers=2))


def _crossing(speed_m_s: float, arrival_s: float) -> Scenario:
    """A person walking straight down across the path at x = 2 m, on it about ``arrival_s`` after the start."""
    y0 = min(PATH_Y_M + speed_m_s * arrival_s, ARENA.height_m - 0.3)
    person = Obstacle(
        "person",
        "human",
        2.0,
        y0,
        radius_m=0.25,
        motion=Motion(((2.0, 0.3),), speed_m_s, loop=False),
    )
    return _scenario((person,), f"crossing_{speed_m_s}")


#: Crossings timed so that without the people layer the swarm touches the person (all but (1.0, 1.2)).
CROSSINGS = [(0.7, 2.0), (1.0, 1.2), (1.0, 1.9), (1.4, 1.3), (1.4, 2.0), (1.4, 2.6)]


@pytest.mark.parametrize(("speed_m_s", "arrival_s"), CROSSINGS)
def test_a_person_crossing_the_path_is_never_touched(speed_m_s, arrival_s):
    sc = _crossing(speed_m_s, arrival_s)
    path = np.array([sc.start_m, sc.goal_m])
    result = fly(sc, path, default_parameter_table(), CONFIG, rng=np.random.default_rng(1))
    assert result.collisions == []
    gap = distances_over_time(result.log, ObstacleField(sc.obstacles)) - CONFIG.simulator.drone_radius_m
    assert gap.min() > 0.05  # every drone's body stays clear of the person's
    assert result.log.pos_m[-1, 0, 0] > 3.0  # and the leader went on past the person's walk


def test_without_the_people_layer_the_same_crossing_is_a_contact():
    from dataclasses import replace

    sc = _crossing(1.4, 2.0)
    ctl = replace(CONFIG.controller, people=replace(CONFIG.controller.people, enabled=False))
    cfg = replace(CONFIG, controller=ctl)
    result = fly(sc, np.array([sc.start_m, sc.goal_m]), default_parameter_table(), cfg)
    assert result.collisions  # the test above is not vacuous


def test_the_speed_limit_holds_near_a_person():
    person = Obstacle("person", "human", 2.4, PATH_Y_M + 0.75, radius_m=0.25)  # 0.5 m beside the path
    sc = _scenario((person,), "standing_person")
    table = default_parameter_table()
    result = fly(sc, np.array([sc.start_m, sc.goal_m]), table, CONFIG, rng=np.random.default_rng(0))
    assert result.collisions == []
    human = table.for_class("human")
    dist = distances_over_time(result.log, ObstacleField(sc.obstacles))[..., 0]  # (T, N)
    inside = dist < human.speed_limit_radius_m
    speed = result.log.speeds_m_s()
    assert inside[:, 0].any() and inside[:, 1:].any()
    assert speed[inside].max() <= human.max_speed_near_m_s + 0.1
    assert speed[~inside].max() > human.max_speed_near_m_s + 0.2  # and faster away from the person


def test_an_open_flight_cruises_at_the_papers_speed():
    sc = _scenario((), "open")
    result = fly(sc, np.array([sc.start_m, sc.goal_m]), default_parameter_table(), CONFIG)
    leader = result.log.speeds_m_s()[:, 0]
    x = result.log.pos_m[:, 0, 0]
    cruise = leader[(x > 1.2) & (x < 2.8)]  # away from the start and the final approach
    assert cruise.size > 10
    assert 1.0 <= float(np.median(cruise)) <= 1.2
    assert float(cruise.max()) <= 1.25


def test_the_simulator_walks_people_on_their_schedule():
    motion = Motion(((1.0, 2.0), (1.0, 3.0)), 1.0, loop=False, leg_speeds_m_s=(0.5, 1.0), pauses_s=(1.0, 0.0))
    walker = Obstacle("walker", "human", 1.0, 1.0, radius_m=0.25, motion=motion)
    sim = SimulatedBackend(_scenario((walker,), "schedule"), 3)
    sim.reset(np.array([[0.5, 2.0, 1.0], [0.3, 2.3, 1.0], [0.3, 1.7, 1.0]]))
    seen = {}
    for _ in range(24 * 5):
        seen[round(sim.now_s(), 3)] = sim.read_obstacle_positions()[0].copy()
        sim.advance(1 / 24)
    expected = {
        0.0: (1.0, 1.0),
        1.0: (1.0, 1.5),
        2.0: (1.0, 2.0),
        2.5: (1.0, 2.0),
        3.5: (1.0, 2.5),
        4.5: (1.0, 3.0),
    }
    for t, xy in expected.items():
        np.testing.assert_allclose(seen[t], xy, atol=1e-6, err_msg=f"t={t}")
