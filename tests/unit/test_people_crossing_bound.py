"""The offline straight-crossing bound (how close walkers force a crossing; ``bench_people.py --feasibility``)."""

from __future__ import annotations

import pytest

from impedance_diffusion.evaluation.crossing_bound import (
    loop_time_s,
    space_time_person_gap_m,
    straight_crossing_separation_m,
)
from impedance_diffusion.world.scenario import Arena, Motion, Obstacle, Scenario, SwarmSettings

COARSE = dict(dt_s=0.02, offset_step_s=0.05)


def _lanes(xs: tuple[float, ...], speed_m_s: float) -> Scenario:
    """Walkers pacing up and down lanes at ``xs`` (0.6 <-> 2.9 m, in phase) across the path y = 1.75 m."""
    walkers = tuple(
        Obstacle(f"p{i}", "human", x, 0.6, radius_m=0.25, motion=Motion(((x, 2.9),), speed_m_s, loop=True))
        for i, x in enumerate(xs)
    )
    return Scenario("lanes", Arena(3.5, 3.5, 1.0), walkers, (0.7, 1.75), (2.8, 1.75), SwarmSettings(2))


def test_one_lane_leaves_room_to_cross_behind_a_fast_walker():
    sep = straight_crossing_separation_m(_lanes((2.1,), 1.4), 1.0, 0.6, **COARSE)
    assert sep >= 0.30  # the people layer's required separation can be kept


def test_two_close_lanes_at_a_fast_pace_cannot_be_crossed_with_the_required_separation():
    scene = _lanes((1.3, 2.2), 1.4)
    limited = straight_crossing_separation_m(scene, 1.0, 0.6, **COARSE)
    assert 0.0 < limited < 0.30
    slow = straight_crossing_separation_m(_lanes((1.3, 2.2), 0.35), 1.0, 0.6, **COARSE)
    assert slow >= 0.30
    assert straight_crossing_separation_m(_lanes((1.3, 2.2), 1.4), 1.5, None, **COARSE) > limited


def test_no_walkers_no_bound():
    assert straight_crossing_separation_m(_lanes((), 1.0), 1.0, 0.6) == pytest.approx(float("inf"))


def test_a_walk_around_the_loop_takes_its_length_over_the_speed():
    (walker,) = _lanes((2.1,), 1.4).obstacles
    assert loop_time_s(walker) == pytest.approx(2 * (2.9 - 0.6) / 1.4)


def test_two_close_fast_lanes_can_be_crossed_with_the_separation_by_waiting_for_the_gap():
    """No straight crossing of E8's two in-phase lanes keeps 0.30 m at 1.4 m/s, but a drone that waits and
    times its way across does: the lanes do not make the separation impossible, the controller does."""
    scene = _lanes((1.3, 2.2), 1.4)
    assert straight_crossing_separation_m(scene, 1.0, 0.6, **COARSE) < 0.30
    assert space_time_person_gap_m(scene, cell_m=0.05, reach_cells=2, time_limit_s=20.0) >= 0.30


def test_the_space_time_bound_is_capped_by_a_person_standing_at_the_start_or_the_goal():
    near_start = Obstacle("p", "human", 1.0, 1.75, radius_m=0.25)
    scene = Scenario("stand", Arena(3.5, 3.5, 1.0), (near_start,), (0.5, 1.75), (2.8, 1.75), SwarmSettings(2))
    bound = space_time_person_gap_m(scene, cell_m=0.05, reach_cells=2, time_limit_s=10.0)
    assert bound == pytest.approx(0.5 - 0.25 - 0.05, abs=0.03)  # the start's own gap, within a cell
    on_goal = Obstacle("p", "human", 2.8, 1.75, radius_m=0.25)
    scene = Scenario("goal", Arena(3.5, 3.5, 1.0), (on_goal,), (0.5, 1.75), (2.8, 1.75), SwarmSettings(2))
    assert space_time_person_gap_m(scene, cell_m=0.05, reach_cells=2, time_limit_s=10.0) < 0.0


def test_the_space_time_bound_has_no_person_to_keep_from():
    assert space_time_person_gap_m(_lanes((), 1.0)) == pytest.approx(float("inf"))
