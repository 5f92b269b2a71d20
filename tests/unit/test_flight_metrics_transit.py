"""Follower speed near obstacles in transit (before the leader's arrival) against all samples."""

from __future__ import annotations

import numpy as np
import pytest

from impedance_diffusion.flight.metrics import FlightLog, compute_flight_metrics, drone_outcomes, transit_mask
from impedance_diffusion.world.obstacle_field import ObstacleField
from impedance_diffusion.world.scenario import Obstacle

POLE = (Obstacle("pole", "cylinder", 2.0, 0.5, radius_m=0.1),)


def arrival_log() -> FlightLog:
    """The leader flies +x at 1 m/s for 2 s and stops at (0, 0); the follower, always within the pole's
    deflection radius (0.5 m from its centre), flies 1 m/s with it, then settles at 0.2 m/s for 2 s."""
    t = np.arange(0.0, 4.0, 0.25)  # 16 steps, 8 before the arrival at t = 2 s
    pos = np.zeros((t.size, 2, 3))
    pos[:, 0, 0] = np.minimum(t, 2.0) - 2.0
    pos[:, 1, :2] = [2.0, 0.0]
    pos[..., 2] = 1.0
    vel = np.zeros_like(pos)
    vel[t < 2.0, :, 0] = 1.0
    vel[t >= 2.0, 1, 1] = 0.2
    n = t.size
    return FlightLog(
        t_s=t,
        pos_m=pos,
        vel_m_s=vel,
        measured_pos_m=pos.copy(),
        setpoints_m=pos.copy(),
        obstacle_xy_m=np.full((n, 1, 2), [2.0, 0.5]),
        human_mode=np.zeros((n, 1), bool),
        deflection_m=np.zeros((n, 1, 2)),
        pair_deflection_m=np.zeros((n, 1, 1)),
        separation_m=np.full(n, 0.5),
        active_obstacle=np.zeros(n, int),
        waypoint_index=np.zeros(n, int),
        stale=np.zeros(n, bool),
        angles_rad=np.array([np.pi / 2]),
        obstacle_names=("pole",),
        obstacle_kinds=("cylinder",),
    )


def metrics(leader_time_to_goal_s):
    return compute_flight_metrics(
        arrival_log(),
        ObstacleField(POLE),
        np.array([0.65]),
        0.05,
        success=True,
        failure_reason=None,
        time_to_goal_s=3.75,
        collisions=[],
        goal_m=np.array([0.0, 0.0]),
        leader_time_to_goal_s=leader_time_to_goal_s,
    )


def test_transit_speed_leaves_out_the_settling_after_the_leaders_arrival():
    m = metrics(2.0)
    assert m["follower_speed_near_m_s"]["cylinder"] == pytest.approx(1.0)
    assert m["follower_speed_near_all_m_s"]["cylinder"] == pytest.approx((8 * 1.0 + 8 * 0.2) / 16)


def test_without_an_arrival_every_sample_is_in_transit():
    m = metrics(None)
    assert m["follower_speed_near_m_s"] == m["follower_speed_near_all_m_s"]
    assert m["follower_speed_near_m_s"]["cylinder"] == pytest.approx(0.6)


def test_transit_mask():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    np.testing.assert_array_equal(transit_mask(t, 2.0), [True, True, False, False])
    assert transit_mask(t, None).all()


def start_to_goal_log() -> FlightLog:
    """Leader and follower fly +x side by side from x = 0 to the goal at x = 4 m: 0.25 m/s over the first
    and the last metre (starting and arriving), 1 m/s in between; the pole is near them all the way."""
    dt = 0.05
    x, xs, vs = 0.0, [], []
    while x < 4.0:
        v = 1.0 if 1.0 <= x < 3.0 else 0.25
        xs.append(x)
        vs.append(v)
        x += v * dt
    n = len(xs)
    pos = np.zeros((n, 2, 3))
    pos[:, :, 0] = np.array(xs)[:, None]
    pos[:, 1, 1] = 0.3
    pos[..., 2] = 1.0
    vel = np.zeros_like(pos)
    vel[:, :, 0] = np.array(vs)[:, None]
    log = arrival_log()
    return FlightLog(
        **{
            **log.__dict__,
            "t_s": np.arange(n) * dt,
            "pos_m": pos,
            "vel_m_s": vel,
            "measured_pos_m": pos.copy(),
            "setpoints_m": pos.copy(),
            "obstacle_xy_m": np.full((n, 1, 2), [2.0, -0.5]),
            "human_mode": np.zeros((n, 1), bool),
            "deflection_m": np.zeros((n, 1, 2)),
            "pair_deflection_m": np.zeros((n, 1, 1)),
            "separation_m": np.full(n, 0.3),
            "active_obstacle": np.zeros(n, int),
            "waypoint_index": np.zeros(n, int),
            "stale": np.zeros(n, bool),
        }
    )


def test_passing_speed_leaves_out_the_start_and_the_arrival():
    m = compute_flight_metrics(
        start_to_goal_log(),
        ObstacleField(POLE),
        np.array([10.0]),  # every sample is inside the deflection radius
        0.05,
        success=True,
        failure_reason=None,
        time_to_goal_s=None,
        collisions=[],
        goal_m=np.array([4.0, 0.0]),
    )
    assert m["follower_speed_near_m_s"]["cylinder"] < 0.5  # dominated by the slow first and last metre
    assert m["follower_speed_passing_m_s"]["cylinder"] == pytest.approx(1.0)
    assert m["leader_speed_passing_m_s"]["cylinder"] == pytest.approx(1.0)


def test_arrival_is_judged_on_the_measured_positions_the_success_rule_read():
    log = arrival_log()  # the leader stops at the goal (0, 0)
    truth = log.pos_m.copy()
    truth[-1, 0, 0] = 0.1006  # ground truth just outside the 0.10 m goal tolerance
    seen = log.pos_m.copy()
    seen[-1, 0, 0] = 0.0994  # the pose the controller (and the success rule) saw, 1.2 mm away
    log = FlightLog(**{**log.__dict__, "pos_m": truth, "measured_pos_m": seen})
    leader = drone_outcomes(log, ObstacleField(POLE), [], np.zeros(2), 0.10, 0.15, 0.05, 1.5)[0]
    assert leader["arrived"] and leader["reason"] is None
    assert leader["final_error_m"] == pytest.approx(0.0994)
