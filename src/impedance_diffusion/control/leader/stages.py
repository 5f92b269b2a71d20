"""The leader's own stages: the waypoint it flies to, the APF command, the setpoint that tracks it.

Between :class:`ApfCommand` and :class:`LeaderSetpoint` the people stages act on the command
(:mod:`~impedance_diffusion.control.people.stages`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from impedance_diffusion.control.apf import (
    WAYPOINT_SPACING_M,
    APFConfig,
    LeaderCommand,
    apf_velocity,
    compensates_lag,
    goal_safety_radius_m,
    path_safety_radius_m,
)
from impedance_diffusion.control.drone import DroneModel
from impedance_diffusion.control.obstacles import ObstacleTable
from impedance_diffusion.control.route import Route
from impedance_diffusion.control.view import StepView


@dataclass(frozen=True)
class LeaderStep:
    """The leader's command as its chain builds it.

    Attributes:
        waypoint_m: (2,) the temporary goal.
        velocity_m_s: (2,) the desired velocity command (before the setpoint's limits).
        max_speed_m_s: speed limit of this step (None: the APF's).
        compensate_lag: the setpoint flies the feed-forward (and the goal braking profile).
        yielding: the command is a yield to a person.
        setpoint_xy_m: (2,) the position setpoint (set by :class:`LeaderSetpoint`).
    """

    waypoint_m: np.ndarray | None = None
    velocity_m_s: np.ndarray | None = None
    max_speed_m_s: float | None = None
    compensate_lag: bool = True
    yielding: bool = False
    setpoint_xy_m: np.ndarray | None = None


class FollowWaypoint:
    """The current waypoint: the next one once the APF point is within the active class's tolerance."""

    def __init__(self, route: Route) -> None:
        self.route = route

    def apply(self, view: StepView, command: LeaderStep) -> LeaderStep:
        waypoint = self.route.tracker.update(view.apf_point_m, view.active.tolerance_m)
        return replace(command, waypoint_m=waypoint)


class ApfCommand:
    """The APF velocity at the APF point (attraction to the waypoint, repulsion with the safety radii capped at
    the path's and the goal's clearance); the lag is compensated unless a person is near (a walker of the last
    step within its class's speed-limit or deflection radius)."""

    def __init__(self, route: Route, table: ObstacleTable, config: APFConfig, drone: DroneModel) -> None:
        self.route, self.table, self.config, self.drone = route, table, config, drone

    def apply(self, view: StepView, command: LeaderStep) -> LeaderStep:
        cfg, route, table = self.config, self.route, self.table
        radius = np.full(table.num_obstacles, cfg.safety_radius_m)
        if cfg.cap_safety_radius_at_path and table.num_obstacles:
            radius = path_safety_radius_m(route.waypoint_clearance_m, route.index, WAYPOINT_SPACING_M, cfg)
        if route.at_final and cfg.cap_safety_radius_at_goal:
            radius = np.minimum(radius, goal_safety_radius_m(view.goal_dist_m, cfg))
        reach = np.where(  # a walker's class without a speed-limit radius: its deflection radius
            view.walking_before,
            np.maximum(table.speed_limit_radius_m, table.deflection_m),
            table.speed_limit_radius_m,
        )
        lag_free = compensates_lag(view.apf_dist_m, table.soft, reach, cfg)
        velocity = apf_velocity(
            view.apf_point_m,
            command.waypoint_m,
            view.apf_dist_m,
            view.normal[0],
            cfg,
            radius,
            route.at_final,
            goal_m=route.goal_m if lag_free else None,
            braking_m_s2=self.drone.braking_m_s2,
        )
        return replace(command, velocity_m_s=velocity, compensate_lag=lag_free)


class LeaderSetpoint:
    """The setpoint: the command limited (speed, acceleration, braking distance from the standing hard
    obstacles), integrated into the reference, plus the lag feed-forward (:class:`~.apf.LeaderCommand`)."""

    def __init__(self, leader: LeaderCommand, table: ObstacleTable) -> None:
        self.leader, self.table = leader, table

    def apply(self, view: StepView, command: LeaderStep) -> LeaderStep:
        still = ~(view.walking | self.table.soft)
        setpoint = self.leader.update(
            view.leader_xy_m,
            command.velocity_m_s,
            command.max_speed_m_s,
            yielding=command.yielding,
            compensate_lag=command.compensate_lag,
            still_dist_m=view.leader_dist_m[still],
            still_normal=view.leader_normal[still],
            drone_velocity_m_s=view.vel_m_s[0, :2],
        )
        return replace(command, setpoint_xy_m=setpoint)


class KeepOffFollowers:
    """The leader's setpoint is kept ``min_gap_m`` (centre to centre) from every follower's position, or as far
    as it is now where it is closer: a follower that a wall, an obstacle or a person's separation holds cannot get
    out of the leader's way, and the followers' own separation from the leader acts on their targets only. A
    yield to a walker is left as it is (held back, the leader met 1.4 m/s walkers within 3 mm).

    ``look_ahead_s`` > 0: the followers are also kept off where their velocity takes them in that time (a leader
    on the space-time plan sets off at once, while the followers still fly to their slots across its way)."""

    def __init__(self, leader: LeaderCommand, min_gap_m: float, look_ahead_s: float = 0.0) -> None:
        self.leader, self.min_gap_m, self.look_ahead_s = leader, float(min_gap_m), float(look_ahead_s)

    def apply(self, view: StepView, command: LeaderStep) -> LeaderStep:
        followers = view.followers_xy_m
        if followers.shape[0] == 0 or command.yielding:  # a yield to a walker goes where it must
            return command
        if self.look_ahead_s > 0.0:
            followers = np.vstack([followers, followers + self.look_ahead_s * view.vel_m_s[1:, :2]])
        wanted = np.asarray(command.setpoint_xy_m, float)[:2]
        need = np.minimum(self.min_gap_m, np.hypot(*(followers - view.leader_xy_m[None, :2]).T))
        out = wanted
        for _ in range(3):
            away = out[None] - followers
            dist = np.hypot(away[:, 0], away[:, 1])
            k = int(np.argmax(need - dist))
            if need[k] - dist[k] <= 1e-9:
                break
            out = out + (need[k] - dist[k]) * away[k] / max(dist[k], 1e-9)
        if out is wanted:
            return command
        self.leader.reference_m = out.copy()
        return replace(command, setpoint_xy_m=out)
