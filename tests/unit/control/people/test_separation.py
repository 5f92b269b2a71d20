"""Speed and separation monitoring: the protective distance, the hard minimum, moving away always free."""

from __future__ import annotations

import numpy as np
import pytest

from impedance_diffusion.control.controller import ControllerConfig
from impedance_diffusion.control.drone import DroneModel
from impedance_diffusion.control.followers.stages import FollowerStep, TargetProjection
from impedance_diffusion.control.people.separation import (
    FollowerSeparation,
    SeparationMonitor,
    protective_bound_m_s,
)

from ..views import World, person, pole, state

DRONE = DroneModel()
KEEP = np.array([0.30 + DRONE.radius_m])


def _protective_distance_m(v_rel: float, v_h: float) -> float:
    t_r, a = DRONE.tracking_lag_s, DRONE.braking_m_s2
    return v_rel * t_r + v_rel * v_rel / (2 * a) + v_h * t_r + KEEP[0]


@pytest.mark.parametrize("v_h", [0.0, 0.7, 1.4])
def test_the_bound_closes_the_gap_at_most_at_the_speed_whose_protective_distance_is_the_gap(v_h):
    for d in (1.0, 2.0, 3.0):
        u = protective_bound_m_s(np.array([d]), np.array([v_h]), KEEP, DRONE)[0]
        assert _protective_distance_m(u + v_h, v_h) == pytest.approx(d)


def test_a_person_walking_at_the_drone_within_the_protective_distance_makes_it_give_way_at_their_speed():
    d = KEEP[0] + 1.0 * DRONE.tracking_lag_s  # the protective distance of a 1 m/s walker with nothing closing
    assert protective_bound_m_s(np.array([d]), np.array([1.0]), KEEP, DRONE)[0] == pytest.approx(-1.0)
    away = protective_bound_m_s(np.array([d]), np.array([-1.0]), KEEP, DRONE)[0]  # walking away counts as 0
    assert away == pytest.approx(protective_bound_m_s(np.array([d]), np.array([0.0]), KEEP, DRONE)[0])


def test_a_person_walking_towards_the_drone_lowers_the_bound_and_inside_the_minimum_it_recedes():
    still, coming = protective_bound_m_s(
        np.array([1.0, 1.0]), np.array([0.0, 1.0]), np.repeat(KEEP, 2), DRONE
    )
    assert coming < still
    inside = protective_bound_m_s(np.array([0.25]), np.array([0.0]), KEEP, DRONE)[0]
    assert inside == pytest.approx(-(KEEP[0] - 0.25) / DRONE.tracking_lag_s)


def _follower_targets(world: World, follower_xy, target_xy, vel_xy=None):
    view = world.view(state([[0.5, 3.0], follower_xy], vel_xy=vel_xy))
    step = FollowerStep(
        np.array([0.5, 3.0, 1.0]),
        np.array([False]),
        pair_separation_m=np.full((1, 1), 0.3),
        xy_m=np.array([target_xy], float),
    )
    cfg = ControllerConfig()
    project = TargetProjection(cfg.formation, cfg.obstacle_impedance, cfg.clearances.obstacle_m, 2)
    return FollowerSeparation(SeparationMonitor(world.table, DRONE), project).apply(view, step).xy_m[0]


def test_a_target_towards_a_standing_person_is_held_back_and_one_away_or_past_is_not():
    world = World((person(2.0, 1.75), pole(3.2, 3.2)), num_drones=2)
    # 0.45 m from the footprint, the target asks 1 m/s straight at the person: held to the bound
    held = _follower_targets(world, [1.3, 1.75], [1.3 + 0.45, 1.75])
    dist = 2.0 - 0.25 - 1.3
    bound = protective_bound_m_s(np.array([dist]), np.array([0.0]), KEEP, DRONE)[0]
    assert (held[0] - 1.3) / DRONE.tracking_lag_s == pytest.approx(bound)
    assert held[1] == pytest.approx(1.75)
    np.testing.assert_allclose(_follower_targets(world, [1.3, 1.75], [0.8, 1.75]), [0.8, 1.75])  # away
    np.testing.assert_allclose(_follower_targets(world, [1.3, 1.75], [1.3, 2.2]), [1.3, 2.2])  # tangential
    far = _follower_targets(world, [0.3, 1.75], [0.6, 1.75])
    np.testing.assert_allclose(far, [0.6, 1.75])  # outside the protective distance nothing changes


def test_a_drone_inside_the_hard_minimum_is_sent_away_and_its_momentum_braked():
    world = World((person(2.0, 1.75), pole(3.2, 3.2)), num_drones=2)
    out = _follower_targets(world, [1.5, 1.75], [1.5, 1.75])  # 0.25 m from the footprint, hovering
    assert out[0] < 1.5
    moving = _follower_targets(world, [1.2, 1.75], [1.2, 1.75], vel_xy=[[0.0, 0.0], [1.0, 0.0]])
    assert moving[0] < 1.2  # flying at the person at 1 m/s: the setpoint pulls it back


def test_a_drone_between_two_people_recedes_from_both_at_once():
    world = World((person(1.6, 2.15, "standing"), person(2.3, 1.55, "walker")), num_drones=2)
    sw = [[2.96, 1.81], [1.84, 1.60]]
    world.view(state(sw), centres_m=[[1.6, 2.15], [2.3, 1.55]])
    view = world.view(state(sw, t_s=0.1), centres_m=[[1.6, 2.15], [2.3, 1.585]])  # walking at 0.35 m/s
    monitor = SeparationMonitor(world.table, DRONE)
    held = monitor.limit(
        view,
        view.pos_m[1:, :2],
        np.zeros((1, 2)),
        np.array([[1.84, 1.60]]),
        view.followers_dist_m,
        view.followers_normal,
    )[0]
    asked = (held - np.array([1.84, 1.60])) / DRONE.tracking_lag_s
    n, bound, _ = monitor.bounds(view, np.zeros((1, 2)), view.followers_dist_m, view.followers_normal)
    assert (-(n[0] @ asked) <= bound[0] + 1e-9).all()  # within both bounds: away from the walker, not
    assert np.hypot(*asked) > 0.3  # onto the standing person
