"""Flight metrics on hand-built logs with known answers."""

import json

import numpy as np
import pytest

from impedance_diffusion.backends.base import CollisionEvent
from impedance_diffusion.flight.metrics import FlightLog, compute_flight_metrics
from impedance_diffusion.world.obstacle_field import ObstacleField
from impedance_diffusion.world.scenario import Obstacle

OBSTACLES = (
    Obstacle("pole", "cylinder", 0.0, 1.0, radius_m=0.1),
    Obstacle("bob", "human", 10.0, 1.0, radius_m=0.25),
)


def make_log(follower_dy=0.0) -> FlightLog:
    """Leader flies +x at 1 m/s along y = 0 for 4 s; one follower at angle 90 deg (R 0.5), shifted by dy."""
    t = np.arange(0, 4.0 + 1e-9, 0.25)
    n_t = t.size
    pos = np.zeros((n_t, 2, 3))
    pos[:, 0, 0] = -2.0 + t
    pos[:, 1, 0] = -2.0 + t
    pos[:, 1, 1] = 0.5 + follower_dy
    pos[..., 2] = 1.0
    vel = np.zeros_like(pos)
    vel[:, :, 0] = 1.0
    vel[t >= 2.0, 1, 0] = 0.5  # the follower slows down from t = 2 s
    pair = np.zeros((n_t, 1, 2))
    pair[8, 0, 0] = 0.02  # one deflection by the pole
    return FlightLog(
        t_s=t,
        pos_m=pos,
        vel_m_s=vel,
        measured_pos_m=pos.copy(),
        setpoints_m=pos.copy(),
        obstacle_xy_m=np.broadcast_to(np.array([[0.0, 1.0], [10.0, 1.0]]), (n_t, 2, 2)).copy(),
        human_mode=np.zeros((n_t, 1), bool),
        deflection_m=np.zeros((n_t, 1, 2)),
        pair_deflection_m=pair,
        separation_m=np.full(n_t, 0.5),
        active_obstacle=np.zeros(n_t, int),
        waypoint_index=np.zeros(n_t, int),
        stale=np.zeros(n_t, bool),
        angles_rad=np.array([np.pi / 2]),
        obstacle_names=("pole", "bob"),
        obstacle_kinds=("cylinder", "human"),
    )


def metrics(log, **kw):
    args = dict(
        success=True, failure_reason=None, time_to_goal_s=4.0, collisions=[], goal_m=np.array([2.0, 0.0])
    )
    args.update(kw)
    return compute_flight_metrics(log, ObstacleField(OBSTACLES), np.array([0.65, 1.0]), 0.05, **args)


def test_clearances_speeds_and_deflection_per_class():
    m = metrics(make_log())
    # follower passes the pole (surface at y = 0.9) at y = 0.5: body gap 0.4 - 0.05
    assert m["follower_min_clearance_m"]["cylinder"] == pytest.approx(0.35)
    assert m["min_clearance_m"]["cylinder"] == pytest.approx(0.35)  # the leader passes 0.9 - 0.05 away
    # inside the pole's deflection radius (0.65 m from its surface): hypot(x, 0.5) < 0.75, |x| < 0.559,
    # so the samples t = 1.5 .. 2.5
    near_t = np.array([1.5, 1.75, 2.0, 2.25, 2.5])
    assert m["follower_speed_near_m_s"]["cylinder"] == pytest.approx(
        np.mean(np.where(near_t >= 2.0, 0.5, 1.0))
    )
    assert m["follower_speed_near_m_s"]["human"] is None  # never near the human
    assert m["max_deflection_m"] == {"cylinder": pytest.approx(0.02), "human": 0.0}
    assert m["min_inter_drone_m"] == pytest.approx(0.5)
    assert m["formation_error_rms_m"] == pytest.approx(0.0, abs=1e-12)
    assert m["leader_path_length_m"] == pytest.approx(4.0)
    assert m["goal_error_m"] == pytest.approx(0.0)
    assert m["success"] and m["time_to_goal_s"] == 4.0 and m["collisions"] == 0


def test_formation_error_is_rms_offset_from_the_circle_slot():
    m = metrics(make_log(follower_dy=0.1))
    assert m["formation_error_rms_m"] == pytest.approx(0.1)
    assert m["min_inter_drone_m"] == pytest.approx(0.6)


def test_metrics_are_strict_json_and_carry_collisions():
    event = CollisionEvent(1.0, 1, "obstacle", "pole", "cylinder", 0.003)
    m = metrics(
        make_log(), success=False, failure_reason="collision", time_to_goal_s=None, collisions=[event]
    )
    text = json.dumps(m, allow_nan=False)
    back = json.loads(text)
    assert back["collisions"] == 1 and back["collision_events"][0]["other"] == "pole"
    assert back["failure_reason"] == "collision" and back["time_to_goal_s"] is None


def test_open_space_rms_en_route_leaves_out_the_goal_zone():
    log = make_log(follower_dy=0.1)
    log.pos_m[log.t_s >= 3.5, 1, 1] += 0.4  # off the circle near the goal (a goal slot): 0.5 m
    m = metrics(log, goal_zone_m=0.6)  # the leader is within 0.6 m of the goal from t = 3.5 s
    assert m["formation_error_open_rms_en_route_m"] == pytest.approx(0.1)
    assert m["formation_error_open_rms_m"] > 0.2
    assert m["formation_error_max_en_route_m"] == pytest.approx(0.1)
