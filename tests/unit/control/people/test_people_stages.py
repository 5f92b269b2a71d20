"""The people model and the people stages, each alone."""

from __future__ import annotations

import numpy as np
import pytest

from impedance_diffusion.control.apf import APFConfig, LeaderCommand
from impedance_diffusion.control.controller import ControllerConfig
from impedance_diffusion.control.drone import DroneModel
from impedance_diffusion.control.followers.stages import FollowerStep, TargetProjection
from impedance_diffusion.control.leader.stages import LeaderStep
from impedance_diffusion.control.people.model import PeopleModel
from impedance_diffusion.control.people.stages import (
    ApproachLimit,
    FollowerYield,
    LeaderYield,
    PlannedApproachLimit,
    SpeedLimits,
    TtcRepulsion,
)
from impedance_diffusion.control.people.tracks import MOVING_SPEED_M_S, ObstacleTracks
from impedance_diffusion.control.people.yielding import SPEED_CAP_BRAKING_M_S2, PeopleConfig
from impedance_diffusion.control.route import Route

from ..views import World, person, pole, state

CFG = PeopleConfig()
SWARM = [[1.0, 1.75], [0.6, 2.0], [0.6, 1.5]]


def _walking_world(y_now: float = 2.2):
    """A view of a person at (1.8, ``y_now``) walking towards the path y = 1.75 (-y) at 1 m/s, 0.8 m ahead of
    the leader (two steps 0.1 s apart, so the people model has tracked the velocity)."""
    world = World((person(1.8, y_now + 0.1), pole(3.2, 3.2)))
    world.view(state(SWARM))
    view = world.view(state(SWARM, t_s=0.1), centres_m=[[1.8, y_now], [3.2, 3.2]])
    return world, view


def test_the_tracks_estimate_velocities_and_mark_walkers():
    tracks = ObstacleTracks(2)
    tracks.update(np.array([[1.0, 1.0], [2.0, 2.0]]), 0.0)
    tracks.update(np.array([[1.0, 1.1], [2.0, 2.0 + MOVING_SPEED_M_S * 0.05]]), 0.1)
    np.testing.assert_allclose(tracks.velocity_m_s, [[0.0, 1.0], [0.0, MOVING_SPEED_M_S / 2]])
    np.testing.assert_array_equal(tracks.walking, [True, False])
    assert tracks.known(0.1)[0]
    assert PeopleModel(tracks, 3, CFG).gaps.tracks is tracks  # gap acceptance reads the same lanes


def test_velocities_a_source_tracks_pass_through_and_are_not_differentiated_again():
    tracks = ObstacleTracks(1)
    tracks.update(np.array([[1.0, 1.0]]), 0.0, np.array([[0.0, 0.8]]))
    np.testing.assert_allclose(tracks.velocity_m_s, [[0.0, 0.8]])
    np.testing.assert_allclose(tracks.raw_velocity_m_s, [[0.0, 0.8]])  # the look-ahead's too, from the first
    tracks.update(np.array([[1.0, 1.5]]), 0.1, np.array([[0.0, 0.7]]))  # 5 m/s by differences: not used
    np.testing.assert_allclose(tracks.velocity_m_s, [[0.0, 0.7]])
    assert tracks.walking[0] and tracks.top_speed_m_s[0] == pytest.approx(0.8)


def test_ttc_repulsion_acts_only_when_someone_walks():
    leader = LeaderCommand(APFConfig(), 1 / 24)
    leader.reset(np.array(SWARM[0]))
    leader.velocity_m_s = np.array([1.0, 0.0])
    stage = TtcRepulsion(leader, CFG)
    still = World((person(1.8, 2.2),)).view(state(SWARM))
    cmd = LeaderStep(velocity_m_s=np.array([1.0, 0.0]))
    np.testing.assert_array_equal(stage.apply(still, cmd).velocity_m_s, [1.0, 0.0])
    _, view = _walking_world()
    pushed = stage.apply(view, cmd).velocity_m_s
    assert not np.allclose(pushed, [1.0, 0.0])


def test_the_approach_limit_bounds_the_speed_towards_a_person():
    world = World((person(1.8, 1.75),))
    view = world.view(state(SWARM))
    limits = SpeedLimits(world.table, CFG, APFConfig().max_speed_m_s)
    out = ApproachLimit(limits).apply(view, LeaderStep(velocity_m_s=np.array([1.5, 0.0])))
    d = view.apf_dist_m[0]
    bound = np.sqrt(
        world.table.speed_limit_m_s[0] ** 2
        + 2 * SPEED_CAP_BRAKING_M_S2 * max(d - world.table.speed_limit_radius_m[0], 0)
    )
    assert out.velocity_m_s[0] <= bound + 1e-9 < 1.5
    assert out.max_speed_m_s == limits.yield_cap_m_s(float(view.speed_caps_m_s[0]))


class _PlanFlying:
    """Whether the space-time plan flies the leader (what the stages ask of :class:`LeaderSpaceTime`)."""

    def __init__(self, on: bool) -> None:
        self.on = on

    def active(self) -> bool:
        return self.on


def test_the_planned_approach_limit_brakes_earlier_and_counts_the_reference_ahead():
    """Outside a person's speed-limit radius the plan's command is held to the ramp that starts two tracking
    lags early (lower than :class:`ApproachLimit`'s); a reference that ran ahead of the drone towards the
    person takes its share off the command; motion along the person is kept."""
    from impedance_diffusion.control.people.stages import PLANNED_REACTION_LAGS
    from impedance_diffusion.control.people.yielding import class_caps_m_s

    world = World((person(2.6, 1.75),))
    view = world.view(state(SWARM))
    limits = SpeedLimits(world.table, CFG, APFConfig().max_speed_m_s)
    drone = DroneModel()
    leader = LeaderCommand(APFConfig(), 1 / 24, drone)
    leader.reset(np.array(SWARM[0]))
    flying = _PlanFlying(True)
    stage = PlannedApproachLimit(limits, leader, drone.tracking_lag_s, flying)
    command = LeaderStep(velocity_m_s=np.array([1.5, 0.4]))
    d = view.dist_m[0, :1]
    assert d[0] > world.table.speed_limit_radius_m[0]  # beyond the radius: the ramp
    lim, radius = world.table.speed_limit_m_s[:1], world.table.speed_limit_radius_m[:1]
    ramp = class_caps_m_s(d[None], lim, radius, SPEED_CAP_BRAKING_M_S2, PLANNED_REACTION_LAGS * 0.45)[0, 0]
    out = stage.apply(view, command)
    assert out.velocity_m_s[0] == pytest.approx(ramp)
    assert out.velocity_m_s[1] == pytest.approx(0.4)
    plain = ApproachLimit(limits).apply(view, command)
    assert out.velocity_m_s[0] < plain.velocity_m_s[0]
    leader.reference_m = np.array(SWARM[0]) + [0.09, 0.0]  # 0.2 m/s carried towards the person
    ahead = stage.apply(view, command)
    assert ahead.velocity_m_s[0] == pytest.approx(ramp - 0.09 / drone.tracking_lag_s)
    flying.on = False  # handed back to the leader's own stages: left as ApproachLimit made it
    np.testing.assert_array_equal(stage.apply(view, command).velocity_m_s, command.velocity_m_s)


def test_the_leader_yields_before_a_walker_crossing_its_way():
    world, view = _walking_world(y_now=2.05)
    route = Route(np.array([[0.5, 1.75], [3.0, 1.75]]), world.field, 0.1, world.table.soft)
    leader = LeaderCommand(APFConfig(), 1 / 24)
    leader.reset(np.array(SWARM[0]))
    leader.velocity_m_s = np.array([1.2, 0.0])
    limits = SpeedLimits(world.table, CFG, APFConfig().max_speed_m_s)
    out = LeaderYield(route, leader, limits, CFG, DroneModel()).apply(
        view, LeaderStep(velocity_m_s=np.array([1.2, 0.0]))
    )
    assert out.yielding and out.velocity_m_s[0] < 1.2
    free = World((pole(3.2, 3.2),)).view(state(SWARM))
    assert (
        not LeaderYield(route, leader, limits, CFG, DroneModel())
        .apply(free, LeaderStep(velocity_m_s=np.ones(2)))
        .yielding
    )


def test_the_yield_leaves_a_plan_whose_trip_keeps_clear_of_the_walkers():
    """The person of ``_walking_world`` walks down onto the path 0.8 m ahead. A plan that waits keeps clear of
    them, and the yield flies its command as it is; a plan that flies on into their way does not."""
    from impedance_diffusion.control.people.space_time import SpaceTimePlan
    from impedance_diffusion.control.people.stages import LeaderSpaceTime

    world, view = _walking_world(y_now=2.3)
    plan = LeaderSpaceTime(
        None, world.tracks, np.array([0]), world.table.radius_m, lambda: np.zeros((0, 2)), 0.05, 1.0
    )
    here = np.array(SWARM[0])
    plan.plan = SpaceTimePlan(0.1, 0.5, np.repeat(here[None], 4, axis=0), 0.4, False)  # waits where it is
    assert plan.keeps_clear(view, CFG)
    on = here[None] + np.outer(np.arange(4), [0.5, 0.0])  # on along the path at 1 m/s, into the person's way
    plan.plan = SpaceTimePlan(0.1, 0.5, on, 0.4, False)
    assert not plan.keeps_clear(view, CFG)
    route = Route(np.array([[0.5, 1.75], [3.0, 1.75]]), world.field, 0.1, world.table.soft)
    leader = LeaderCommand(APFConfig(), 1 / 24)
    leader.reset(here)
    limits = SpeedLimits(world.table, CFG, APFConfig().max_speed_m_s)
    plan.plan = SpaceTimePlan(0.1, 0.5, np.repeat(here[None], 4, axis=0), 0.4, False)
    command = LeaderStep(velocity_m_s=np.array([0.05, 0.0]))
    out = LeaderYield(route, leader, limits, CFG, DroneModel(), plan).apply(view, command)
    assert not out.yielding
    np.testing.assert_array_equal(out.velocity_m_s, command.velocity_m_s)


def test_without_walkers_slow_targets_pass_and_the_last_yield_flags_stay():
    world = World((pole(3.2, 3.2),))
    view = world.view(state(SWARM))
    cfg = ControllerConfig()
    project = TargetProjection(cfg.formation, cfg.obstacle_impedance, cfg.clearances.obstacle_m, 1)
    limits = SpeedLimits(world.table, CFG, 1.5)
    slow = np.array([[0.7, 2.0], [0.7, 1.5]])  # 0.1 m from each follower: 0.22 m/s over the lag
    step = FollowerStep(
        np.array([1.0, 1.75, 1.0]), np.array([True, False]), pair_separation_m=np.full((2, 2), 0.3), xy_m=slow
    )
    out = FollowerYield(limits, project, CFG, DroneModel()).apply(view, step)
    np.testing.assert_allclose(out.xy_m, slow)
    np.testing.assert_array_equal(out.yielding, [True, False])  # decided again only when someone walks


def test_a_follower_whose_target_runs_into_a_walker_yields():
    world, view = _walking_world(y_now=2.3)
    cfg = ControllerConfig()
    project = TargetProjection(cfg.formation, cfg.obstacle_impedance, cfg.clearances.obstacle_m, 2)
    limits = SpeedLimits(world.table, CFG, 1.5)
    # follower 0 heads for the walker's way (its target asks 1.35 m/s; it is checked at its 1.0 m/s yield cap)
    into = np.array([[1.2, 1.9], [0.7, 1.5]])
    step = FollowerStep(
        np.array([1.0, 1.75, 1.0]), np.zeros(2, bool), pair_separation_m=np.full((2, 2), 0.3), xy_m=into
    )
    out = FollowerYield(limits, project, CFG, DroneModel()).apply(view, step)
    np.testing.assert_array_equal(out.yielding, [True, False])
    assert out.xy_m[0, 0] < 1.2
