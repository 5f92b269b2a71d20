"""Re-planning around a person who blocks the way: when it triggers, and the world the new path is planned on."""

from __future__ import annotations

import numpy as np
import pytest

from impedance_diffusion.control.obstacles import ObstacleTable
from impedance_diffusion.errors import ConfigError
from impedance_diffusion.flight.replan import AHEAD_SPACING_M, BlockageMonitor, ReplanConfig, snapshot_world
from impedance_diffusion.planning.scenario_planning import replan_on_snapshot
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.world.obstacle_field import ObstacleField
from impedance_diffusion.world.scenario import Arena, Motion, Obstacle, Scenario, SwarmSettings

PERSON = Obstacle(
    "person", "human", 1.9, 3.2, radius_m=0.25, height_m=1.75, motion=Motion(((1.9, 1.75),), 0.6, False)
)
POLE = Obstacle("pole", "cylinder", 2.5, 0.8, radius_m=0.1, height_m=2.0)
WORLD = Scenario("w", Arena(3.5, 3.5, 1.0), (PERSON, POLE), (0.6, 1.75), (3.0, 1.75), SwarmSettings(2))
GOAL = np.array([3.0, 1.75])
CENTRES = np.array([[1.9, 1.75], [2.5, 0.8]])  # the person stands on the way


def _people(obstacles):
    """Which obstacles are people: the Table I parameter table's ``soft`` column."""
    return ObstacleTable.build(default_parameter_table(), ObstacleField(obstacles), "cylinder", "cylinder").soft


PEOPLE = _people(WORLD.obstacles)


def _monitor(**kw):
    return BlockageMonitor(WORLD.obstacles, PEOPLE, GOAL, 0.1, ReplanConfig(**kw))


def _feed(monitor, times, leader_xs, centres=CENTRES):
    fired = []
    for t, x in zip(times, leader_xs, strict=True):
        name = monitor.update(t, np.array([x, 1.75]), centres)
        if name is not None:
            fired.append((round(t, 2), name))
    return fired


def test_a_leader_held_near_a_person_triggers_after_the_blocked_time():
    times = np.arange(0.0, 5.0, 0.05)
    # progresses to x = 1.3 in the first second, then hovers in front of the person at 0.6 m
    xs = np.minimum(0.6 + 0.7 * times, 1.3)
    fired = _feed(_monitor(blocked_time_s=3.0), times, xs)
    # the last progress of 0.2 m was reached at x >= 1.1 + ..., about t = 0.71 s; 3 s later it fires, once
    assert len(fired) == 1 and fired[0][1] == "person"
    assert 3.6 <= fired[0][0] <= 4.1


def test_a_leader_that_keeps_progressing_never_triggers():
    times = np.arange(0.0, 10.0, 0.05)
    xs = 0.6 + 0.23 * times  # slow (0.23 m/s) but steady
    assert _feed(_monitor(), times, xs) == []


def test_no_person_near_no_trigger():
    times = np.arange(0.0, 6.0, 0.05)
    far = np.array([[1.9, 3.3], [2.5, 0.8]])  # the person is 1.6 m off the hovering leader
    assert _feed(_monitor(person_radius_m=1.5), times, np.full(times.shape, 1.3), far) == []


def test_at_most_max_replans_each_after_a_fresh_blocked_time():
    times = np.arange(0.0, 10.0, 0.05)
    fired = _feed(_monitor(blocked_time_s=1.0, max_replans=2), times, np.full(times.shape, 1.3))
    assert len(fired) == 2 and fired[1][0] - fired[0][0] == pytest.approx(1.0, abs=0.06)


def test_disabled_never_triggers():
    times = np.arange(0.0, 6.0, 0.05)
    assert _feed(_monitor(enabled=False), times, np.full(times.shape, 1.3)) == []


def test_the_snapshot_freezes_obstacles_where_they_are_and_enlarges_people():
    assert PEOPLE.tolist() == [True, False]
    snap = snapshot_world(WORLD, WORLD.obstacles, PEOPLE, CENTRES, np.array([1.3, 1.7]), 0.3)
    person, pole = snap.obstacles
    assert (person.x_m, person.y_m, person.motion) == (1.9, 1.75, None)
    assert person.radius_m == pytest.approx(0.55)
    assert pole == POLE  # a standing obstacle is unchanged
    assert snap.start_m == (1.3, 1.7) and snap.goal_m == WORLD.goal_m


def _walking(vy_m_s: float, horizon_s: float = 2.0) -> np.ndarray:
    """(T, 2, 2) the predicted centres of WORLD's obstacles: the person walks along x = 1.9 from CENTRES at
    ``vy_m_s``, the pole stands."""
    t = np.arange(1, int(round(horizon_s / 0.1)) + 1)[:, None] * 0.1
    person = np.hstack([np.full_like(t, 1.9), 1.75 + vy_m_s * t])
    return np.stack([person, np.broadcast_to(CENTRES[1], person.shape)], axis=1)


def test_a_walker_also_stands_where_they_are_predicted_and_a_standing_obstacle_does_not():
    snap = snapshot_world(WORLD, WORLD.obstacles, PEOPLE, CENTRES, np.array([1.0, 1.75]), 0.3, _walking(-0.6))
    person, pole, *copies = snap.obstacles
    assert pole == POLE and (person.x_m, person.y_m) == (1.9, 1.75)
    ys = [person.y_m] + [c.y_m for c in copies]
    assert len(copies) >= 10 and ys[-1] == pytest.approx(1.75 - 0.6 * 2.0)
    assert np.all(-np.diff(ys) >= AHEAD_SPACING_M - 1e-9)  # down the walker's way, spaced
    assert all(c.radius_m == pytest.approx(0.55) and c.x_m == 1.9 and c.motion is None for c in copies)
    assert len({c.name for c in snap.obstacles}) == len(snap.obstacles)


@pytest.mark.parametrize("vy_m_s", [-0.6, 0.6])
def test_the_new_way_passes_behind_a_walker_where_they_have_been(vy_m_s):
    start = np.array([1.0, 1.75])
    snap = snapshot_world(WORLD, WORLD.obstacles, PEOPLE, CENTRES, start, 0.3, _walking(vy_m_s))
    path = replan_on_snapshot(snap, start, GOAL)
    k = int(np.argmin(np.abs(path[:, 0] - 1.9)))  # where the way crosses the walker's line
    assert (path[k, 1] - 1.75) * vy_m_s < -0.5  # on the side the walker comes from, clear of them


def test_an_unrecognised_obstacle_is_a_person_because_its_parameters_are_soft():
    # perception could not name it: the most cautious parameter set is soft, so it blocks and is enlarged
    # like a person, while a named pole stays what its class says
    blob = Obstacle("blob_0", "unknown", 1.9, 1.75, radius_m=0.25, height_m=1.0)
    obstacles = (blob, POLE)
    people = _people(obstacles)
    assert people.tolist() == [True, False]
    monitor = BlockageMonitor(obstacles, people, GOAL, 0.1, ReplanConfig(blocked_time_s=1.0))
    times = np.arange(0.0, 3.0, 0.05)
    assert _feed(monitor, times, np.full(times.shape, 1.3))[0][1] == "blob_0"
    snap = snapshot_world(WORLD, obstacles, people, CENTRES, np.array([1.3, 1.7]), 0.3)
    assert snap.obstacles[0].radius_m == pytest.approx(0.55) and snap.obstacles[1] == POLE


def test_a_person_by_class_name_alone_is_not_one_when_the_table_says_hard():
    not_people = np.zeros(2, bool)
    monitor = BlockageMonitor(WORLD.obstacles, not_people, GOAL, 0.1, ReplanConfig(blocked_time_s=1.0))
    times = np.arange(0.0, 5.0, 0.05)
    assert _feed(monitor, times, np.full(times.shape, 1.3)) == []
    snap = snapshot_world(WORLD, WORLD.obstacles, not_people, CENTRES, np.array([1.3, 1.7]), 0.3)
    assert snap.obstacles[0].radius_m == pytest.approx(PERSON.radius_m)


@pytest.mark.parametrize(
    "field,value",
    [
        ("blocked_time_s", 0.0),
        ("min_progress_m", float("nan")),
        ("max_replans", -1),
        ("enabled", 1),
        ("walker_ahead_s", -1.0),
    ],
)
def test_bad_settings_name_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        ReplanConfig(**{field: value})
