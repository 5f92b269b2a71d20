"""The people layer (control.people), walking schedules (world.scenario.Motion) and the speed-limit fields."""

from __future__ import annotations

import numpy as np
import pytest

from impedance_diffusion.control.apf import APFConfig, apf_velocity, cruise_attraction
from impedance_diffusion.control.people import (
    PeopleConfig,
    choose_safe_velocity,
    clamp_steps,
    closest_approach,
    predicted_separation_m,
    speed_cap_m_s,
    ttc_repulsion,
)
from impedance_diffusion.control.people.tracks import ObstacleTracks
from impedance_diffusion.control.people.yielding import STATIC_CLEARANCE_M, STATIC_HORIZON_S
from impedance_diffusion.errors import ConfigError
from impedance_diffusion.retrieval.database import default_parameter_table, parse_database
from impedance_diffusion.retrieval.parameters import ImpedanceParameters, LinkImpedance, most_cautious
from impedance_diffusion.world.obstacle_field import ObstacleField
from impedance_diffusion.world.scenario import Motion, Obstacle
from impedance_diffusion.world.scenario_io import parse_scenario, scenario_to_dict

CFG = PeopleConfig()


def test_config_rejects_bad_values_naming_the_field():
    with pytest.raises(ConfigError, match="horizon_s"):
        PeopleConfig(horizon_s=0.0)
    with pytest.raises(ConfigError, match="yield_speed_m_s"):
        PeopleConfig(yield_speed_m_s=0.0)


def test_tracker_estimates_velocity_from_positions_only():
    tracker = ObstacleTracks(2, smoothing=0.5)
    for k in range(10):
        t = k / 24
        tracker.update(np.array([[1.0 + 1.4 * t, 2.0], [0.5, 0.5]]), t)
        vel = tracker.velocity_m_s
    np.testing.assert_allclose(vel, [[1.4, 0.0], [0.0, 0.0]], atol=1e-9)
    tracker.update(np.array([[9.0, 9.0], [0.5, 0.5]]), 9 / 24 - 1.0)  # an older reading is ignored
    np.testing.assert_allclose(tracker.velocity_m_s[0], [1.4, 0.0], atol=1e-9)


def test_closest_approach_of_a_crossing():
    # drone at the origin flying +x at 1 m/s; person at (2, -1) walking +y at 1 m/s: they meet at t = 1.5 s
    t, rel = closest_approach(np.array([-2.0, 1.0]), np.array([1.0, -1.0]), horizon_s=5.0)
    assert t == pytest.approx(1.5)
    np.testing.assert_allclose(rel, [-0.5, -0.5])
    t, _ = closest_approach(np.array([-2.0, 1.0]), np.array([1.0, -1.0]), horizon_s=1.0)
    assert t == pytest.approx(1.0)  # clipped at the horizon
    t, _ = closest_approach(np.array([2.0, 0.0]), np.array([1.0, 0.0]), horizon_s=5.0)
    assert t == 0.0  # moving apart: closest now


def test_ttc_repulsion_pushes_away_from_the_predicted_approach_and_grows_as_it_nears():
    drone, v = np.zeros(2), np.array([1.0, 0.0])
    radius = np.array([0.25])

    def push(person_x: float) -> np.ndarray:
        # the person walks +y and crosses the drone's line just behind it: at t* it is below-behind the drone
        person = np.array([[person_x, -person_x + 0.1]])
        return ttc_repulsion(drone, v, person, np.array([[0.0, 1.0]]), radius, CFG)

    far, near = push(1.2), push(0.6)
    p = drone - np.array([0.6, -0.5])
    t, rel = closest_approach(p, v - np.array([0.0, 1.0]), CFG.horizon_s)
    assert float(near @ rel) > 0  # along the drone-minus-person direction at the closest approach
    assert np.hypot(*near) > np.hypot(*far) > 0
    none = ttc_repulsion(drone, v, np.array([[0.0, 3.0]]), np.array([[0.0, 1.0]]), radius, CFG)
    np.testing.assert_array_equal(none, [0.0, 0.0])  # walking away: no push


def test_yield_triggers_only_when_the_predicted_separation_falls_below_the_minimum():
    drone, desired = np.array([0.0, 0.0]), np.array([1.0, 0.0])
    radius = np.array([0.25])
    walker, walker_v = np.array([[1.0, -1.0]]), np.array([[0.0, 1.0]])  # crosses 1 m ahead in 1 s
    assert predicted_separation_m(
        drone[None], desired[None], walker, walker_v, radius, CFG.horizon_s
    ).min() < (CFG.min_separation_m)
    v, yielded = choose_safe_velocity(
        drone, desired, walker, walker_v, radius, CFG, back_dir=np.array([-1.0, 0])
    )
    assert yielded
    sep = predicted_separation_m(drone[None], v[None], walker, walker_v, radius, CFG.horizon_s)
    assert sep.min() >= CFG.min_separation_m - 1e-9  # the chosen velocity keeps clear
    far = np.array([[1.0, -3.0]])  # same walk, 2 s later: no conflict within the horizon
    v, yielded = choose_safe_velocity(drone, desired, far, walker_v, radius, CFG)
    assert not yielded and np.array_equal(v, desired)


def test_the_desired_velocity_is_checked_at_the_speed_it_is_flown():
    """At 2 m/s the drone would cross ahead of the walker; capped at 1 m/s it meets them, so it yields."""
    drone, desired = np.zeros(2), np.array([2.0, 0.0])
    walker, walker_v, radius = np.array([[1.0, -1.6]]), np.array([[0.0, 1.0]]), np.array([0.25])
    v, yielded = choose_safe_velocity(drone, desired, walker, walker_v, radius, CFG)
    assert not yielded and np.array_equal(v, desired)  # no cap: the fast crossing is safe
    v, yielded = choose_safe_velocity(drone, desired, walker, walker_v, radius, CFG, max_speed_m_s=1.0)
    assert yielded and np.hypot(*v) <= 1.0 + 1e-9
    sep = predicted_separation_m(drone[None], v[None], walker, walker_v, radius, CFG.horizon_s)
    assert sep.min() >= CFG.min_separation_m - 1e-9


def test_yield_never_steps_into_a_static_obstacle():
    drone, desired = np.zeros(2), np.array([1.0, 0.0])
    walker, walker_v, radius = np.array([[1.0, -1.0]]), np.array([[0.0, 1.0]]), np.array([0.25])
    # a wall 0.2 m behind the drone and one 0.2 m to its left: backing off and turning left are refused
    dist, normal = np.array([0.2, 0.2]), np.array([[1.0, 0.0], [0.0, -1.0]])
    v, yielded = choose_safe_velocity(
        drone, desired, walker, walker_v, radius, CFG, np.array([-1.0, 0.0]), None, dist, normal
    )
    assert yielded
    assert (dist + normal @ v * STATIC_HORIZON_S >= np.minimum(STATIC_CLEARANCE_M, dist) - 1e-9).all()


def test_speed_cap_inside_and_outside_the_influence_radius():
    limit, radius = np.array([0.6, np.inf]), np.array([1.0, 0.5])
    cap = speed_cap_m_s(np.array([[0.5, 0.1], [1.0, 3.0], [1.5, 3.0]]), limit, radius, braking_m_s2=1.5)
    np.testing.assert_allclose(cap[:2], [0.6, 0.6])
    assert cap[2] == pytest.approx(np.sqrt(0.36 + 2 * 1.5 * 0.5))
    assert speed_cap_m_s(np.zeros((2, 0)), limit[:0], radius[:0], 1.5).tolist() == [np.inf, np.inf]
    out = clamp_steps(np.array([[1.0, 0.0], [0.1, 0.0]]), np.zeros((2, 2)), np.array([0.6, 0.6]), 0.5)
    np.testing.assert_allclose(out, [[0.3, 0.0], [0.1, 0.0]])


def test_cruise_floor_on_the_attraction_only_before_the_final_waypoint():
    cfg = APFConfig()
    near = np.array([0.2, 0.0])  # 0.3 m/s by the plain law
    v = apf_velocity(np.zeros(2), near, np.zeros(0), np.zeros((0, 2)), cfg, at_final=False)
    assert np.hypot(*v) == pytest.approx(cfg.cruise_speed_m_s)
    v = apf_velocity(np.zeros(2), near, np.zeros(0), np.zeros((0, 2)), cfg, at_final=True)
    assert np.hypot(*v) == pytest.approx(cfg.attraction_gain_per_s * 0.2)
    np.testing.assert_array_equal(cruise_attraction(np.zeros(2), 1.1), [0.0, 0.0])


def test_walking_schedule_with_per_leg_speeds_and_pauses():
    motion = Motion(
        ((2.0, 0.0), (2.0, 1.0)), 1.0, loop=True, leg_speeds_m_s=(0.5, 1.0, 2.0), pauses_s=(1.0, 0, 0.5)
    )
    # legs: (0,0)->(2,0) 4 s, stop 1 s; ->(2,1) 1 s; ->(0,0) |(2,1)| / 2 s, stop 0.5 s
    back = np.hypot(2.0, 1.0) / 2.0
    expected = {
        0.0: (0.0, 0.0),
        2.0: (1.0, 0.0),
        4.5: (2.0, 0.0),
        5.5: (2.0, 0.5),
        6.0 + back / 2: (1.0, 0.5),
        6.0 + back + 0.25: (0.0, 0.0),
        6.5 + back + 2.0: (1.0, 0.0),  # second lap
    }
    obstacle = Obstacle("walker", "human", 0.0, 0.0, radius_m=0.25, motion=motion)
    field = ObstacleField((obstacle,))
    for t, xy in expected.items():
        np.testing.assert_allclose(obstacle.position_at(t), xy, atol=1e-9, err_msg=f"t={t}")
        np.testing.assert_allclose(field.centres_at(t)[0], xy, atol=1e-9, err_msg=f"t={t}")
    _, _, period = motion.schedule((0.0, 0.0))
    assert period == pytest.approx(6.5 + back)


def test_random_pauses_are_seeded_bounded_and_round_trip():
    base = Motion(((1.0, 0.0),), 1.0, loop=False)
    paused = Motion(((1.0, 0.0),), 1.0, loop=False, random_pause_max_s=2.0, random_pause_seed=7)
    t_base, _, _ = base.schedule((0.0, 0.0))
    t_paused, _, _ = paused.schedule((0.0, 0.0))
    assert 0.0 <= t_paused[-1] - t_base[-1] <= 2.0
    assert paused.schedule((0.0, 0.0))[0].tolist() == t_paused.tolist()
    data = {
        "arena": {"width_m": 3.0, "height_m": 3.0},
        "start_m": [0.3, 0.3],
        "goal_m": [2.5, 2.5],
        "obstacles": [
            {
                "name": "p",
                "kind": "human",
                "x_m": 1.5,
                "y_m": 1.0,
                "motion": {
                    "waypoints_m": [[1.5, 2.0]],
                    "speed_m_s": 1.0,
                    "leg_speeds_m_s": [1.4, 0.5],
                    "pauses_s": [0.5, 2.0],
                    "random_pause_max_s": 1.0,
                    "random_pause_seed": 3,
                },
            }
        ],
    }
    scenario = parse_scenario(data, "walk.yaml")
    assert scenario.obstacles[0].motion.leg_speeds_m_s == (1.4, 0.5)
    assert parse_scenario(scenario_to_dict(scenario), "again.yaml") == scenario
    data["obstacles"][0]["motion"]["pauses_s"] = [0.5]  # one per leg: two legs with the way back
    with pytest.raises(ConfigError, match="pauses_s"):
        parse_scenario(data, "walk.yaml")
    with pytest.raises(ConfigError, match="leg_speeds_m_s"):
        Motion(((1.0, 0.0),), 1.0, loop=False, leg_speeds_m_s=(6.0,))


def test_table_i_carries_the_per_class_speed_limits():
    table = default_parameter_table()
    human = table.for_class("human")
    assert human.max_speed_near_m_s == pytest.approx(0.6)
    assert human.speed_limit_radius_m == pytest.approx(human.obstacle_deflection_m)
    for name in ("cylinder", "chair", "trolley", "gate"):
        assert 1.0 <= table.for_class(name).max_speed_near_m_s <= 1.2
    assert table.conservative.max_speed_near_m_s == pytest.approx(0.6)
    assert table.conservative.speed_limit_radius_m == pytest.approx(1.2)
    link = LinkImpedance(1, 1, 1)
    with pytest.raises(ConfigError, match="speed_limit_radius_m"):
        ImpedanceParameters(link, link, 0.5, 0.5, 0.3, max_speed_near_m_s=0.5)
    plain = ImpedanceParameters(link, link, 0.5, 0.5, 0.3)
    assert "max_speed_near_m_s" not in plain.to_dict()
    assert most_cautious({"a": plain}).max_speed_near_m_s is None
    entry = {
        "name": "cone",
        "drone_drone": {"mass_kg": 1, "stiffness_n_per_m": 1, "damping_ns_per_m": 1},
        "drone_obstacle": {"mass_kg": 1, "stiffness_n_per_m": 1, "damping_ns_per_m": 1},
        "separation_distance_m": 0.5,
        "obstacle_deflection_m": 0.5,
        "global_path_tolerance_m": 0.3,
        "max_speed_near_m_s": 0.8,
        "descriptions": ["a cone"],
    }
    with pytest.raises(ConfigError, match="speed_limit_radius_m"):
        parse_database({"version": "1", "classes": [entry]}, "db.yaml")
    entry["speed_limit_radius_m"] = 0.7
    db = parse_database({"version": "1", "classes": [entry]}, "db.yaml")
    assert db.get_class("cone").params.speed_limit_radius_m == pytest.approx(0.7)
