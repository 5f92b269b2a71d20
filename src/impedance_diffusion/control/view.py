"""One control step's snapshot of the world: :class:`StepView`, built once per step by :class:`ViewBuilder`.

Every stage of the leader's and the followers' chains reads the measured state through the view: the
surface distances and normals of the APF point, the goal, the followers and the measured leader from ONE
batched obstacle query (now, and at the moving obstacles' look-ahead positions), the followers' constraints
(obstacles, look-ahead positions, arena walls), the active obstacle, the people model's walkers and the
tracked velocities. Queries at points the stages compute (targets after a push, candidate slots) go through
:meth:`StepView.query`, against the same obstacle centres.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from impedance_diffusion.control.obstacles import ObstacleTable
from impedance_diffusion.control.people.tracks import ObstacleTracks
from impedance_diffusion.swarm_state import SwarmState
from impedance_diffusion.world.obstacle_field import ObstacleField
from impedance_diffusion.world.scenario import Arena

_WALL_NORMALS = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])


@dataclass(frozen=True)
class ActiveObstacle:
    """The obstacle nearest to the APF point and what it selects.

    Attributes:
        index: its index (-1: the scene has no obstacle).
        kind: its class (the default class when there is none).
        tolerance_m: waypoint tolerance.
        separation_m: formation radius R it asks for.
        hard_link: (3,) the hard set's drone--drone link ``[m, k, d]``.
    """

    index: int
    kind: str
    tolerance_m: float
    separation_m: float
    hard_link: np.ndarray


@dataclass(frozen=True)
class Walkers:
    """The obstacles walking now: centres (P, 2), tracked velocities (P, 2) and radii (P,)."""

    centres_m: np.ndarray
    velocity_m_s: np.ndarray
    radius_m: np.ndarray

    def as_tuple(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.centres_m, self.velocity_m_s, self.radius_m


@dataclass(frozen=True)
class StepView:
    """What one step sees (N = 1 + F drones, O obstacles, K = O [+ O look-ahead] [+ 4 walls] constraints).

    Attributes:
        t_s: time of the measured state.
        pos_m, vel_m_s: (N, 3) measured drone states, leader first.
        centres_m: (O, 2) obstacle centres.
        apf_point_m: (2,) where the leader's APF is evaluated (its reference).
        goal_m: (2,) the route's goal.
        dist_m, normal: (3 + F, O) distances and (3 + F, O, 2) outward normals of [APF point, goal, followers,
            measured leader], one batched query.
        follower_dist_m, follower_normal: (F, K) and (F, K, 2) the followers' constraints: the obstacles now,
            at their look-ahead positions (when any moves) and the arena walls (inward normals).
        follower_obstacle_index: (K,) the obstacle of each of those constraints (-1: a wall).
        active: the active obstacle.
        walking: (O,) bool, the people model's walkers now.
        walking_before: (O,) bool, its walkers of the previous step.
        walkers: the walkers' centres, velocities and radii (None: nobody walks, or the layer is off).
        obstacle_velocity_m_s: (O, 2) the tracked (smoothed) velocities (zero with the people layer off).
        leader_velocity_m_s: (3,) finite-difference velocity of the measured leader.
        speed_caps_m_s: (1 + F,) speed each drone may fly by the per-class limits (inf: none), the leader
            at its APF point.
        goal_reached: the measured leader is within the goal tolerance of the goal.
        field: the obstacle geometry (for :meth:`query`).
    """

    t_s: float
    pos_m: np.ndarray
    vel_m_s: np.ndarray
    centres_m: np.ndarray
    apf_point_m: np.ndarray
    goal_m: np.ndarray
    dist_m: np.ndarray
    normal: np.ndarray
    follower_dist_m: np.ndarray
    follower_normal: np.ndarray
    follower_obstacle_index: np.ndarray
    active: ActiveObstacle
    walking: np.ndarray
    walking_before: np.ndarray
    walkers: Walkers | None
    obstacle_velocity_m_s: np.ndarray
    leader_velocity_m_s: np.ndarray
    speed_caps_m_s: np.ndarray
    goal_reached: bool
    field: ObstacleField

    @property
    def num_followers(self) -> int:
        return self.pos_m.shape[0] - 1

    @property
    def leader_xy_m(self) -> np.ndarray:
        return self.pos_m[0, :2]

    @property
    def followers_xy_m(self) -> np.ndarray:
        return self.pos_m[1:, :2]

    @property
    def apf_dist_m(self) -> np.ndarray:
        """(O,) distances of the APF point."""
        return self.dist_m[0]

    @property
    def goal_dist_m(self) -> np.ndarray:
        """(O,) distances of the goal."""
        return self.dist_m[1]

    @property
    def followers_dist_m(self) -> np.ndarray:
        """(F, O) distances of the followers now."""
        return self.dist_m[2:-1]

    @property
    def followers_normal(self) -> np.ndarray:
        return self.normal[2:-1]

    @property
    def leader_dist_m(self) -> np.ndarray:
        """(O,) distances of the measured leader."""
        return self.dist_m[-1]

    @property
    def leader_normal(self) -> np.ndarray:
        return self.normal[-1]

    def query(self, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(S, O) distances and (S, O, 2) normals of computed points against this step's centres."""
        return self.field.query(points_m, self.centres_m)


class FiniteDifference:
    """Velocity of a measured quantity from its last two distinct samples (zero until there are two)."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._prev: np.ndarray | None = None
        self._prev_t: float | None = None
        self.velocity: np.ndarray | None = None

    def update(self, value: np.ndarray, t_s: float) -> np.ndarray | None:
        """The velocity after sample ``value`` at ``t_s`` (None before two samples)."""
        if self._prev is not None and self._prev_t is not None and t_s > self._prev_t:
            self.velocity = (value - self._prev) / (t_s - self._prev_t)
        if self._prev_t is None or t_s > self._prev_t:
            self._prev, self._prev_t = np.array(value, float), t_s
        return self.velocity


class ViewBuilder:
    """Builds each step's :class:`StepView` (feeds the obstacles' tracks, holds the leader's finite difference).

    Args:
        field_: obstacle geometry.
        table: the obstacle table.
        arena: when given, its walls are constraints of the followers.
        tracks: the obstacles' tracks (fed here once per step: the look-ahead extrapolates their finite
            differences, the people layer reads their smoothed velocities and walkers).
        people: the people layer is on (walkers in the view).
        default_class: the active class without obstacles.
        lookahead_s: look-ahead time of the moving obstacles' positions (None: no look-ahead constraints).
        goal_tolerance_m: the goal counts as reached within this distance of the measured leader.
        speed_caps: (D, O) distances -> (D,) speed caps, or None (no per-class limits).
    """

    def __init__(
        self,
        field_: ObstacleField,
        table: ObstacleTable,
        arena: Arena | None,
        tracks: ObstacleTracks,
        people: bool,
        default_class: str,
        lookahead_s: float | None,
        goal_tolerance_m: float,
        speed_caps: Callable[[np.ndarray], np.ndarray] | None,
    ) -> None:
        self.field, self.table, self.arena = field_, table, arena
        self.tracks, self.people = tracks, people
        self.default_class, self.lookahead_s, self.speed_caps = default_class, lookahead_s, speed_caps
        self.goal_tolerance_m = goal_tolerance_m
        self.leader_velocity = FiniteDifference()
        self.walking = np.zeros(field_.num_obstacles, dtype=bool)

    def reset(self) -> None:
        self.leader_velocity.reset()
        self.tracks.reset()
        self.walking[:] = False

    def build(
        self,
        state: SwarmState,
        centres_m: np.ndarray,
        apf_point_m: np.ndarray,
        goal_m: np.ndarray,
        obstacle_velocity_m_s: np.ndarray | None = None,
    ) -> StepView:
        """The view of ``state`` with the (O, 2) obstacle centres (and velocities, when the source tracks
        them: they pass through the tracks as they are)."""
        pos = np.asarray(state.pos_m, float)
        vel = np.asarray(state.vel_m_s, float)
        points = np.vstack([apf_point_m[None, :], goal_m[None, :], pos[1:, :2], pos[:1, :2]])
        self.tracks.update(centres_m, state.t_s, obstacle_velocity_m_s)
        moving = self.tracks.raw_velocity_m_s if self.lookahead_s is not None else None
        f = pos.shape[0] - 1
        index = np.arange(self.field.num_obstacles)
        if moving is None or not np.any(moving):
            dist, normal = self.field.query(points, centres_m)
            f_dist, f_normal = dist[2 : 2 + f], normal[2 : 2 + f]
        else:
            index = np.concatenate([index, index])
            ahead = centres_m + moving * self.lookahead_s
            both_d, both_n = self.field.query_batched(
                np.stack([points, points]), np.stack([centres_m, ahead])
            )
            dist, normal = both_d[0], both_n[0]
            f_dist = np.hstack([dist[2 : 2 + f], both_d[1, 2 : 2 + f]])
            f_normal = np.concatenate([normal[2 : 2 + f], both_n[1, 2 : 2 + f]], axis=1)
        if self.arena is not None:
            f_dist, f_normal = _with_walls(self.arena, pos[1:, :2], f_dist, f_normal)
            index = np.concatenate([index, np.full(4, -1)])
        walking_before = self.walking.copy()
        walkers, velocity = None, np.zeros((self.field.num_obstacles, 2))
        if self.people and self.field.num_obstacles:
            velocity, self.walking = self.tracks.velocity_m_s.copy(), self.tracks.walking.copy()
            if self.walking.any():
                w = self.walking
                walkers = Walkers(np.asarray(centres_m, float)[w], velocity[w], self.table.radius_m[w])
        leader_vel = self.leader_velocity.update(pos[0], state.t_s)
        rows = dist[[0, *range(2, 2 + f)]]
        caps = np.full(1 + f, np.inf) if self.speed_caps is None else self.speed_caps(rows)
        return StepView(
            t_s=state.t_s,
            pos_m=pos,
            vel_m_s=vel,
            centres_m=centres_m,
            apf_point_m=apf_point_m,
            goal_m=goal_m,
            dist_m=dist,
            normal=normal,
            follower_dist_m=f_dist,
            follower_normal=f_normal,
            follower_obstacle_index=index,
            active=self._active(dist[0]),
            walking=self.walking.copy(),
            walking_before=walking_before,
            walkers=walkers,
            obstacle_velocity_m_s=velocity,
            leader_velocity_m_s=leader_vel if leader_vel is not None else np.zeros(3),
            speed_caps_m_s=caps,
            goal_reached=bool(
                np.hypot(pos[0, 0] - goal_m[0], pos[0, 1] - goal_m[1]) <= self.goal_tolerance_m
            ),
            field=self.field,
        )

    def _active(self, dist_apf: np.ndarray) -> ActiveObstacle:
        t = self.table
        if dist_apf.shape[0] == 0:
            d = t.default
            return ActiveObstacle(
                -1, self.default_class, d.global_path_tolerance_m, d.separation_distance_m, t.default_link
            )
        i = int(np.argmin(dist_apf))
        hard = t.drone_drone[i] if not t.soft[i] else t.hard_link
        return ActiveObstacle(i, t.kinds[i], float(t.tolerance_m[i]), float(t.separation_m[i]), hard)


def _with_walls(arena: Arena, xy: np.ndarray, dist: np.ndarray, normal: np.ndarray):
    """Append the arena's four walls (inward normals) to the (F, K) distances and (F, K, 2) normals."""
    walls = np.stack([xy[:, 0], arena.width_m - xy[:, 0], xy[:, 1], arena.height_m - xy[:, 1]], axis=1)
    inward = np.broadcast_to(_WALL_NORMALS, (xy.shape[0], 4, 2))
    return np.hstack([dist, walls]), np.concatenate([normal, inward], axis=1)
