"""The people stages of the leader's and the followers' chains (walkers from :class:`~.model.PeopleModel`).

Leader: :class:`TtcRepulsion`, :class:`ApproachLimit`, :class:`LeaderGapAcceptance` or
:class:`LeaderSpaceTime` and :class:`PlannedApproachLimit`, :class:`LeaderYield` (before its setpoint) and
:class:`YieldClearance` (after it).
Followers: :class:`LaneSlotTurn` (the formation's orientation near the goal), :class:`FollowerGapAcceptance`
(before the safety projections) and :class:`FollowerYield` (after the escape).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from impedance_diffusion.control.apf import LeaderCommand
from impedance_diffusion.control.drone import DroneModel
from impedance_diffusion.control.followers.stages import FollowerStep, TargetProjection
from impedance_diffusion.control.leader.stages import LeaderStep
from impedance_diffusion.control.obstacles import ObstacleTable
from impedance_diffusion.control.people.lane_slots import LaneSlots, candidate_slots_m, slot_margin_m
from impedance_diffusion.control.people.model import PeopleModel
from impedance_diffusion.control.people.space_time import (
    LOOK_AHEAD_S,
    MAX_WALKER_SPEED_M_S,
    REPLAN_S,
    SpaceTimePlan,
    SpaceTimePlanner,
    reflected_inside,
)
from impedance_diffusion.control.people.tracks import ObstacleTracks
from impedance_diffusion.control.people.yielding import (
    SPEED_CAP_BRAKING_M_S2,
    STATIC_CLEARANCE_M,
    PeopleConfig,
    choose_safe_velocity,
    clamp_steps,
    limit_approach_speed,
    required_separation_m,
    speed_cap_m_s,
    ttc_repulsion,
)
from impedance_diffusion.control.route import Route
from impedance_diffusion.control.view import StepView
from impedance_diffusion.world.scenario import Arena

#: The braking ramp of :class:`PlannedApproachLimit` starts this many tracking lags early: the lead the drone
#: is to fly shows up in its velocity late (a standing person 0.5 m beside the path, limit 0.6 m/s: 0.69 m/s at
#: the radius with 1, 0.62 with 2).
PLANNED_REACTION_LAGS = 2.0

#: A drone's braking point for the yield check: its position plus its measured velocity times this (s).
BRAKING_LOOKAHEAD_S = 0.25


class SpeedLimits:
    """The per-class speed limits (Table I's ``max_speed_near_m_s`` within ``speed_limit_radius_m``)."""

    def __init__(self, table: ObstacleTable, config: PeopleConfig, max_speed_m_s: float) -> None:
        self.table, self.config, self.max_speed_m_s = table, config, max_speed_m_s

    def caps_m_s(self, dist_m: np.ndarray) -> np.ndarray:
        """(D,) speed allowed to each drone (inf: none) from (D, O) surface distances."""
        t = self.table
        return speed_cap_m_s(dist_m, t.speed_limit_m_s, t.speed_limit_radius_m, SPEED_CAP_BRAKING_M_S2)

    def yield_cap_m_s(self, cap_m_s: float | None) -> float:
        """Speed a yield may fly at: the class cap, raised to ``yield_speed_m_s``, within the APF limit."""
        if cap_m_s is None or not np.isfinite(cap_m_s):
            return self.max_speed_m_s
        return min(self.max_speed_m_s, max(cap_m_s, self.config.yield_speed_m_s))

    def limit_approach(
        self,
        vel: np.ndarray,
        dist: np.ndarray,
        normal: np.ndarray,
        walking: np.ndarray,
        reaction_s: float = 0.0,
        carried_m_s: np.ndarray | None = None,
    ) -> np.ndarray:
        """(D, 2) velocities with the approach speed towards each obstacle within its class's limit (the ramp
        outside the radius ``reaction_s`` early, less the (D, 2) ``carried_m_s``: see
        :func:`~.yielding.limit_approach_speed`)."""
        t = self.table
        return limit_approach_speed(
            vel,
            dist,
            normal,
            t.speed_limit_m_s,
            t.speed_limit_radius_m,
            SPEED_CAP_BRAKING_M_S2,
            guarded=~walking,
            reaction_s=reaction_s,
            carried_m_s=carried_m_s,
        )


def static_gap(view: StepView) -> Callable[[np.ndarray], np.ndarray]:
    """(N, 2) points -> (N,) smallest surface distance from the obstacles not walking now (the yield's
    stopping-trajectory check)."""
    still = ~view.walking

    def gap(points_m: np.ndarray) -> np.ndarray:
        if not still.any():
            return np.full(len(points_m), np.inf)
        return view.query(points_m)[0][:, still].min(axis=1)

    return gap


def _all_walkers(view: StepView, table: ObstacleTable):
    """Every obstacle as gap acceptance reads it: centres, tracked velocities, radii."""
    return view.centres_m, view.obstacle_velocity_m_s, table.radius_m


class TtcRepulsion:
    """A push away from each walker's predicted closest approach, added to the APF command."""

    def __init__(self, leader: LeaderCommand, config: PeopleConfig) -> None:
        self.leader, self.config = leader, config

    def apply(self, view: StepView, command: LeaderStep) -> LeaderStep:
        if view.walkers is None:
            return command
        push = ttc_repulsion(
            view.apf_point_m, self.leader.velocity_m_s, *view.walkers.as_tuple(), self.config
        )
        return replace(command, velocity_m_s=command.velocity_m_s + push)


class ApproachLimit:
    """The leader's approach speed towards each obstacle within its class's limit; its speed within the
    yield speed where a limit applies."""

    def __init__(self, limits: SpeedLimits) -> None:
        self.limits = limits

    def apply(self, view: StepView, command: LeaderStep) -> LeaderStep:
        cap = float(view.speed_caps_m_s[0])
        velocity = self.limits.limit_approach(
            command.velocity_m_s[None], view.dist_m[:1], view.normal[:1], view.walking
        )[0]
        return replace(
            command,
            velocity_m_s=velocity,
            max_speed_m_s=self.limits.yield_cap_m_s(cap) if np.isfinite(cap) else None,
        )


class PlannedApproachLimit:
    """The space-time plan's command within each standing obstacle's approach limit, as the drone will fly it
    (a walker is left to the plan, which times its way past them, and to the yield: limited towards walkers
    too, 3 more of the walker sweep's runs at up to 1.0 m/s timed out).

    The plan's command replaces the one :class:`ApproachLimit` limited, and the drone flies it late: it goes
    on at the speed it has for a while, and the reference it tracks can run ahead of it. So the braking ramp
    outside a limit's radius starts :data:`PLANNED_REACTION_LAGS` tracking lags early, and the velocity the drone
    carries on top of the command (the reference's lead over the measured leader over the tracking lag) is
    taken off the approach speed allowed."""

    def __init__(
        self, limits: SpeedLimits, leader: LeaderCommand, tracking_lag_s: float, plan: LeaderSpaceTime
    ) -> None:
        self.limits, self.leader, self.tracking_lag_s, self.plan = limits, leader, float(tracking_lag_s), plan

    def apply(self, view: StepView, command: LeaderStep) -> LeaderStep:
        if not self.plan.active():  # the leader's own stages fly it, and ApproachLimit limited them
            return command
        carried = (self.leader.reference_m[:2] - view.leader_xy_m[:2]) / self.tracking_lag_s
        standing = np.where(view.walking, np.inf, view.dist_m[0])  # a walker is the plan's and the yield's
        velocity = self.limits.limit_approach(
            command.velocity_m_s[None],
            standing[None],
            view.normal[:1],
            view.walking,
            PLANNED_REACTION_LAGS * self.tracking_lag_s,
            carried[None],
        )[0]
        return replace(command, velocity_m_s=velocity)


class LeaderGapAcceptance:
    """Before a walker's lane the leader waits, and crosses in a predicted gap (``control.people.gap_acceptance``)."""

    def __init__(self, people: PeopleModel, table: ObstacleTable, config: PeopleConfig) -> None:
        self.people, self.table, self.config = people, table, config

    def apply(self, view: StepView, command: LeaderStep) -> LeaderStep:
        cfg, gaps = self.config, self.people.gaps
        velocity = gaps.velocities_m_s(
            view.leader_xy_m[None],
            view.goal_m[None],
            command.velocity_m_s[None],
            _all_walkers(view, self.table),
            cfg.min_separation_m,
            SPEED_CAP_BRAKING_M_S2,
            view.t_s,
            0,
            False,
        )
        if gaps.state[0] == 0:
            return command
        return replace(command, velocity_m_s=velocity[0])


class LeaderYield:
    """The leader yields to walkers: the safe command nearest to the limited one (``choose_safe_velocity``).

    With the space-time ``plan`` given, a command of a plan whose trip keeps clear of every walker
    (:meth:`LeaderSpaceTime.keeps_clear`) is flown as it is: the yield checks the acceleration-limited command
    at constant velocity, which while the leader turns onto a new trip points where the trip does not go
    (E8_A at 0.7 m/s: the yield took the leader between the two lanes to 0.18 m from a walker)."""

    def __init__(
        self,
        route: Route,
        leader: LeaderCommand,
        limits: SpeedLimits,
        config: PeopleConfig,
        drone: DroneModel,
        plan: LeaderSpaceTime | None = None,
    ) -> None:
        self.route, self.leader, self.limits, self.config, self.drone = route, leader, limits, config, drone
        self.plan = plan

    def apply(self, view: StepView, command: LeaderStep) -> LeaderStep:
        if view.walkers is None:
            return replace(command, yielding=False)
        if self.plan is not None and self.plan.keeps_clear(view, self.config):
            return replace(command, yielding=False)
        x, v = view.leader_xy_m, view.vel_m_s[0, :2]
        still = ~view.walking
        velocity, yielded = choose_safe_velocity(
            np.stack([x, view.apf_point_m, x + v * BRAKING_LOOKAHEAD_S]),
            self.leader.limited(command.velocity_m_s, command.max_speed_m_s),
            *view.walkers.as_tuple(),
            self.config,
            back_dir=self.route.back_direction(),
            static_dist_m=view.apf_dist_m[still],
            static_normal=view.normal[0][still],
            max_speed_m_s=self.limits.yield_cap_m_s(command.max_speed_m_s),
            static_gap_m=static_gap(view),
            drone_vel_m_s=v,
            accel_m_s2=self.drone.braking_m_s2,
        )
        cap = self.limits.yield_cap_m_s(command.max_speed_m_s) if yielded else command.max_speed_m_s
        return replace(command, velocity_m_s=velocity, yielding=bool(yielded), max_speed_m_s=cap)


class LeaderSpaceTime:
    """The leader flies a space-time plan among the people (:mod:`~.space_time`): its velocity command points
    at the plan's point ``LOOK_AHEAD_S`` ahead; the plan is made again every ``REPLAN_S`` from the leader's
    reference, with every person predicted by the tracks and seen from the leader and each follower's slot."""

    def __init__(
        self,
        planner: SpaceTimePlanner,
        tracks: ObstacleTracks,
        people_index: np.ndarray,
        radius_m: np.ndarray,
        slot_offsets_m: Callable[[], np.ndarray],
        drone_radius_m: float,
        max_speed_m_s: float,
    ) -> None:
        self.planner, self.tracks, self.people_index = planner, tracks, np.asarray(people_index, int)
        self.radius_m, self.slot_offsets_m = np.asarray(radius_m, float), slot_offsets_m
        self.drone_radius_m, self.max_speed_m_s = drone_radius_m, max_speed_m_s
        self.plan: SpaceTimePlan | None = None

    def reset(self) -> None:
        self.plan = None

    def active(self) -> bool:
        """The plan flies the leader: nobody has been seen walking ``MAX_WALKER_SPEED_M_S`` or faster."""
        return bool(self.tracks.top_speed_m_s[self.people_index].max() < MAX_WALKER_SPEED_M_S)

    def _replan(self, view: StepView) -> SpaceTimePlan:
        planner, h = self.planner, self.people_index
        times = np.arange(planner.steps + 1) * planner.grid.step_s
        centres = self.tracks.predict_m(
            view.centres_m[h], view.obstacle_velocity_m_s[h], times, h
        )  # (T, H, 2)
        centres = reflected_inside(centres, planner.size_m, self.radius_m[h])
        offsets = np.vstack([np.zeros((1, 2)), np.asarray(self.slot_offsets_m(), float).reshape(-1, 2)])
        seen = centres[:, :, None, :] - offsets[None, None]  # (T, H, S, 2): a person as each slot sees them
        radius = np.repeat(self.radius_m[h], offsets.shape[0])
        from_slot = np.tile(np.arange(offsets.shape[0]) > 0, len(h))
        gaps = planner.gaps_m(seen.reshape(len(times), -1, 2), radius, self.drone_radius_m, from_slot)
        return planner.plan(view.t_s, view.apf_point_m, gaps, planner.slot_step_cost(offsets[1:]))

    def keeps_clear(self, view: StepView, config: PeopleConfig) -> bool:
        """The plan flies the leader and its trip over the next ``horizon_s`` keeps ``min_separation_m`` (or
        the separation the leader has now, where less) from every walker at constant velocity."""
        if self.plan is None or view.walkers is None or not self.active():
            return False
        times = np.linspace(0.0, config.horizon_s, 16)
        trip = np.stack([self.plan.at(view.t_s + t) for t in times])  # (T, 2)
        xy, vel, radius = (np.asarray(a, float) for a in view.walkers.as_tuple())
        people = xy[None] + vel[None] * times[:, None, None]  # (T, P, 2)
        gap = np.hypot(*(trip[:, None] - people).transpose(2, 0, 1)) - radius[None]
        now = np.hypot(*(view.leader_xy_m[None, :2] - xy).T) - radius
        return bool((gap.min(axis=0) >= required_separation_m(now, config)).all())

    def apply(self, view: StepView, command: LeaderStep) -> LeaderStep:
        if not self.active():
            self.plan = None
            return command
        if self.plan is None or view.t_s - self.plan.t0_s >= REPLAN_S - 1e-9:
            self.plan = self._replan(view)
        v = (self.plan.at(view.t_s + LOOK_AHEAD_S) - view.apf_point_m) / LOOK_AHEAD_S
        speed = float(np.hypot(v[0], v[1]))
        if speed > self.max_speed_m_s:
            v *= self.max_speed_m_s / speed
        return replace(command, velocity_m_s=v, compensate_lag=True)


class UnlessPlanned:
    """A leader stage that steps aside while the space-time plan flies the leader (:class:`LeaderSpaceTime`)."""

    def __init__(self, stage, plan: LeaderSpaceTime | None) -> None:
        self.stage, self.plan = stage, plan

    def apply(self, view: StepView, command: LeaderStep) -> LeaderStep:
        if self.plan is not None and self.plan.active():
            return command
        return self.stage.apply(view, command)


class YieldClearance:
    """A yield's setpoint is pushed out to ``yielding.STATIC_CLEARANCE_M`` from the obstacles not walking now
    (a few passes along the outward normal of the nearest); the leader's reference follows it."""

    def __init__(self, leader: LeaderCommand, config: PeopleConfig) -> None:
        self.leader, self.config = leader, config

    def apply(self, view: StepView, command: LeaderStep) -> LeaderStep:
        still = ~view.walking
        if not command.yielding or not still.any():
            return command
        clearance = STATIC_CLEARANCE_M
        out = np.asarray(command.setpoint_xy_m, float)[:2].copy()
        for _ in range(4):
            d, n = view.query(out[None])
            d, n = d[0][still], n[0][still]
            k = int(np.argmin(d))
            if d[k] >= clearance:
                break
            out = out + (clearance - d[k]) * n[k]
        self.leader.reference_m = out.copy()
        return replace(command, setpoint_xy_m=out)


class LaneSlotTurn:
    """Near the goal the formation turns so its slots keep clear of the walkers' known lanes
    (:mod:`~impedance_diffusion.control.people.lane_slots`)."""

    def __init__(
        self,
        people: PeopleModel,
        slots: LaneSlots,
        route: Route,
        table: ObstacleTable,
        arena: Arena | None,
        config: PeopleConfig,
        dt_s: float,
        lane_clearance_m: float,
    ) -> None:
        self.people, self.slots, self.route, self.table = people, slots, route, table
        self.arena, self.config, self.dt_s, self.lane_clearance_m = arena, config, dt_s, lane_clearance_m

    def apply(self, view: StepView, command: FollowerStep) -> FollowerStep:
        cfg, slots, sep = self.config.lane_slots, self.slots, command.separation_m
        known = self.people.tracks.known(view.t_s)
        goal = self.route.goal_m
        to_goal = float(np.hypot(view.leader_xy_m[0] - goal[0], view.leader_xy_m[1] - goal[1]))
        near = self.route.at_final and to_goal <= cfg.trigger_distance_m
        if known.any() and (slots.active or near):
            slots.active = True
            xy = candidate_slots_m(goal, slots.candidates, sep)  # (K, F, 2)
            flat = xy.reshape(-1, 2)
            lane = self.people.tracks.lane_distance_m(flat, known, self.table.radius_m[known])
            lane = lane.reshape(*xy.shape[:2], -1)
            static = None
            if (~known).any():
                static = view.query(flat)[0][:, ~known].reshape(*xy.shape[:2], -1)
            size = None if self.arena is None else (self.arena.width_m, self.arena.height_m)
            slots.choose(slot_margin_m(xy, lane, static, size, self.lane_clearance_m))
        return replace(command, angles_rad=slots.advance(sep, self.dt_s))


class FollowerGapAcceptance:
    """A follower whose target lies across a walker's lane waits before it and crosses in a gap (its target
    read as a velocity over the drone's tracking lag)."""

    def __init__(
        self, people: PeopleModel, table: ObstacleTable, config: PeopleConfig, drone: DroneModel
    ) -> None:
        self.people, self.table, self.config, self.drone = people, table, config, drone

    def apply(self, view: StepView, command: FollowerStep) -> FollowerStep:
        cfg, gaps = self.config, self.people.gaps
        lead, x_f, xy = self.drone.tracking_lag_s, view.followers_xy_m, command.xy_m
        velocity = gaps.velocities_m_s(
            x_f,
            xy,
            (xy - x_f) / lead,
            _all_walkers(view, self.table),
            cfg.min_separation_m,
            SPEED_CAP_BRAKING_M_S2,
            view.t_s,
            1,
            True,
        )
        gap_xy = x_f + velocity * lead
        return replace(command, xy_m=np.where((gaps.state[1:] != 0)[:, None], gap_xy, xy))


class FollowerYield:
    """Each follower's target, read as a velocity over the drone's tracking lag, yields to walkers; the others keep
    their approach speed within the class limits; every step stays within the yield speed; then the safety
    projections again (the obstacle clearance has the last word)."""

    def __init__(
        self, limits: SpeedLimits, project: TargetProjection, config: PeopleConfig, drone: DroneModel
    ) -> None:
        self.limits, self.project, self.config, self.drone = limits, project, config, drone

    def apply(self, view: StepView, command: FollowerStep) -> FollowerStep:
        caps = view.speed_caps_m_s[1:]
        if view.walkers is None and not np.isfinite(caps).any():
            return command
        cfg, lead = self.config, self.drone.tracking_lag_s
        pos, vel = view.followers_xy_m, view.vel_m_s[1:, :2]
        dist, normal = view.followers_dist_m, view.followers_normal
        still = ~view.walking
        out = np.asarray(command.xy_m, float).copy()
        yielding = command.yielding.copy()
        if view.walkers is not None:
            gap = static_gap(view)
            for j in range(view.num_followers):
                v, yielded = choose_safe_velocity(
                    np.stack([pos[j], pos[j] + vel[j] * BRAKING_LOOKAHEAD_S]),
                    (out[j] - pos[j]) / lead,
                    *view.walkers.as_tuple(),
                    cfg,
                    static_dist_m=dist[j][still],
                    static_normal=normal[j][still],
                    max_speed_m_s=self.limits.yield_cap_m_s(float(caps[j])),
                    static_gap_m=gap,
                    drone_vel_m_s=vel[j],
                    accel_m_s2=self.drone.braking_m_s2,
                )
                yielding[j] = yielded
                out[j] = pos[j] + v * lead
        if np.isfinite(caps).any():
            yield_caps = np.array([self.limits.yield_cap_m_s(float(c)) for c in caps])
            steady = ~yielding
            if steady.any():
                v = (out[steady] - pos[steady]) / lead
                v = self.limits.limit_approach(v, dist[steady], normal[steady], view.walking)
                out[steady] = pos[steady] + v * lead
            out = clamp_steps(out, pos, yield_caps, lead)
        command = replace(command, yielding=yielding)
        return replace(command, xy_m=self.project(out, view, command))
