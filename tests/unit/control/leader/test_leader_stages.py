"""The leader's own stages, each alone: waypoint, APF command, setpoint."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from impedance_diffusion.control.apf import APFConfig, LeaderCommand
from impedance_diffusion.control.drone import DroneModel
from impedance_diffusion.control.leader.stages import (
    ApfCommand,
    FollowWaypoint,
    KeepOffFollowers,
    LeaderSetpoint,
    LeaderStep,
)
from impedance_diffusion.control.route import Route

from ..views import World, person, pole, state

PATH = np.array([[0.5, 1.75], [3.0, 1.75]])


def test_the_waypoint_moves_on_once_the_apf_point_is_within_the_tolerance():
    world = World((pole(2.0, 3.0),))
    route = Route(PATH, world.field, 0.1, world.table.soft)
    stage = FollowWaypoint(route)
    at_start = world.view(state([[0.5, 1.75], [0.3, 2.0], [0.3, 1.5]]))
    first = stage.apply(at_start, LeaderStep())
    tolerance = at_start.active.tolerance_m  # the cylinder's 0.3 m
    assert route.index > 0 and first.waypoint_m[0] - 0.5 >= tolerance - 1e-9  # the ones within it are passed
    index = route.index
    behind = world.view(state([[0.5, 1.75], [0.3, 2.0], [0.3, 1.5]]), apf_point_m=(0.2, 1.75))
    np.testing.assert_allclose(stage.apply(behind, LeaderStep()).waypoint_m, first.waypoint_m)  # not reached
    assert route.index == index


def test_the_apf_pushes_a_leader_that_strays_towards_a_pole_away_from_it():
    def command(obstacles):
        world = World(obstacles)
        route = Route(PATH, world.field, 0.1, world.table.soft)
        view = world.view(state([[1.4, 1.9], [1.2, 2.0], [1.2, 1.5]]))
        return ApfCommand(route, world.table, APFConfig(), DroneModel()).apply(
            view, LeaderStep(waypoint_m=np.array([1.6, 1.75]))
        )

    pushed, free = command((pole(1.5, 2.2),)), command((pole(3.3, 3.3),))
    assert pushed.velocity_m_s[1] < free.velocity_m_s[1] - 0.1  # away from the pole at +y
    assert free.velocity_m_s[0] > 0 and free.compensate_lag


def test_the_lag_is_not_compensated_near_a_person_who_walked_last_step():
    world = World((person(1.8, 1.75),))
    route = Route(PATH, world.field, 0.1, world.table.soft)
    stage = ApfCommand(route, world.table, APFConfig(), DroneModel())
    world.view(state([[1.0, 1.75], [0.8, 2.0], [0.8, 1.5]]))
    view = world.view(state([[1.0, 1.75], [0.8, 2.0], [0.8, 1.5]], t_s=0.1), centres_m=[[1.8, 1.85]])
    assert view.walking.any() and not view.walking_before.any()
    start = LeaderStep(waypoint_m=np.array([1.2, 1.75]))
    near = stage.apply(view, start)
    radius = world.table.speed_limit_radius_m[0]
    assert (
        view.apf_dist_m[0] < radius
    )  # a standing person within the limit radius: the lag is not compensated
    assert not near.compensate_lag


def test_a_yield_setpoint_is_the_measured_position_plus_the_command_over_the_lag():
    world = World((pole(3.0, 3.0),))
    cfg = APFConfig()
    leader = LeaderCommand(cfg, 1 / 24)
    leader.reset(np.array([1.0, 1.75]))
    view = world.view(state([[1.0, 1.75], [0.8, 2.0], [0.8, 1.5]]))
    step = LeaderStep(waypoint_m=np.array([1.5, 1.75]), velocity_m_s=np.array([-0.4, 0.0]))
    out = LeaderSetpoint(leader, world.table).apply(view, replace(step, yielding=True))
    np.testing.assert_allclose(out.setpoint_xy_m, [1.0 - 0.4 * DroneModel().tracking_lag_s, 1.75])
    leader.reset(np.array([1.0, 1.75]))
    free = LeaderSetpoint(leader, world.table).apply(view, replace(step, velocity_m_s=np.array([1.0, 0.0])))
    np.testing.assert_allclose(leader.velocity_m_s, [DroneModel().max_accel_m_s2 / 24, 0.0])  # limited in acceleration
    assert 1.0 < free.setpoint_xy_m[0] < 1.0 + 1.0 * (1 / 24 + DroneModel().tracking_lag_s)


def test_a_standing_person_is_never_capped_at_the_paths_clearance():
    # a person may step into the path, so where they stood when it was planned bounds nothing; a pole's
    # clearance from the path does
    world = World((person(1.8, 2.1), pole(2.4, 1.4)))
    assert world.table.soft.tolist() == [True, False]
    route = Route(PATH, world.field, 0.1, world.table.soft)
    clearance = route.waypoint_clearance_m
    assert np.isinf(clearance[:, 0]).all()
    assert np.isfinite(clearance[:, 1]).all() and clearance[:, 1].min() == pytest.approx(0.35 - 0.15, abs=0.06)


def test_the_leader_setpoint_stops_short_of_a_follower_that_cannot_move_away():
    """A follower held 0.25 m ahead of the leader: a setpoint 0.15 m on stops 0.20 m from it (centre to centre);
    one that moves away, is far from every follower or yields to a walker is left as it was."""
    world = World((pole(3.3, 3.3),))
    leader = LeaderCommand(APFConfig(), 1 / 24)
    stage = KeepOffFollowers(leader, 0.20)
    view = world.view(state([[1.0, 1.75], [1.25, 1.75], [0.7, 1.5]]))
    held = stage.apply(view, LeaderStep(setpoint_xy_m=np.array([1.15, 1.75])))
    np.testing.assert_allclose(held.setpoint_xy_m, [1.05, 1.75], atol=1e-9)
    np.testing.assert_allclose(leader.reference_m, held.setpoint_xy_m)  # the reference does not run on
    for free in ([0.9, 1.75], [1.0, 2.3]):
        command = LeaderStep(setpoint_xy_m=np.array(free))
        assert stage.apply(view, command) is command
    yielding = LeaderStep(setpoint_xy_m=np.array([1.15, 1.75]), yielding=True)
    assert stage.apply(view, yielding) is yielding  # a yield to a walker goes where it must
    closer = world.view(state([[1.0, 1.75], [1.1, 1.75], [0.7, 1.5]]))  # already 0.10 m apart
    kept = stage.apply(closer, LeaderStep(setpoint_xy_m=np.array([1.05, 1.75])))
    np.testing.assert_allclose(kept.setpoint_xy_m, [1.0, 1.75], atol=1e-9)  # not pushed closer than now


def test_with_a_look_ahead_the_leader_setpoint_keeps_off_where_a_follower_is_flying():
    """A follower 0.6 m ahead flying back at 1 m/s towards the leader: without a look-ahead a setpoint 0.15 m on is
    left as it is; with 0.45 s the setpoint stays where the leader is, as far as it is now from where the follower
    will be (0.15 m ahead, closer than the 0.20 m gap)."""
    world = World((pole(3.3, 3.3),))
    view = world.view(state([[1.0, 1.75], [1.6, 1.75], [0.7, 1.5]], [[0.0, 0.0], [-1.0, 0.0], [0.0, 0.0]]))
    command = LeaderStep(setpoint_xy_m=np.array([1.15, 1.75]))
    assert KeepOffFollowers(LeaderCommand(APFConfig(), 1 / 24), 0.20).apply(view, command) is command
    ahead = KeepOffFollowers(LeaderCommand(APFConfig(), 1 / 24), 0.20, look_ahead_s=0.45).apply(view, command)
    np.testing.assert_allclose(ahead.setpoint_xy_m, [1.0, 1.75], atol=1e-9)
