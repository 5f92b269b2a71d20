"""The record of one flight and the metrics computed from it.

A :class:`FlightLog` holds one row per control step (T rows): time, the true drone states (measured ones when
the backend has no ground truth), setpoints, obstacle centres and the controller's internal signals. Drone 0
is the leader. :func:`compute_flight_metrics` reduces it to a JSON-ready mapping; per-class values are keyed
by obstacle class and are None where the class never came into play.

Definitions (all distances horizontal, at flight altitude):

* clearance: surface distance from a drone's centre to an obstacle footprint minus the drone radius (the gap
  between the bodies; negative = contact);
* ``follower_speed_near_m_s[c]``: mean follower speed over the samples where the follower is inside the
  deflection radius (surface distance ``< d_def``) of an obstacle of class ``c``;
* ``formation_error_rms_m``: RMS over time and followers of ``|x_j - (x_L + r_j)|`` with ``r_j`` on the circle
  of the radius in use at that step;
* ``max_deflection_m[c]``: largest obstacle-impedance displacement caused by an obstacle of class ``c``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from impedance_diffusion.backends.base import CollisionEvent
from impedance_diffusion.control.formation import formation_offsets_m
from impedance_diffusion.errors import field_error
from impedance_diffusion.world.obstacle_field import ObstacleField


@dataclass(frozen=True)
class FlightLog:
    """Per-control-step record of a flight (T steps, N drones, F = N - 1 followers, O obstacles).

    Built by keyword from named arrays; the shapes are checked on construction.

    Attributes:
        t_s: (T,) time.
        pos_m, vel_m_s: (T, N, 3) drone states (ground truth when available).
        measured_pos_m: (T, N, 3) positions the controller saw.
        setpoints_m: (T, N, 3) setpoints sent (after the safety layer).
        obstacle_xy_m: (T, O, 2) obstacle centres.
        human_mode: (T, F) bool, follower's formation link in the soft set.
        deflection_m: (T, F, 2) obstacle-impedance displacement of each follower target.
        pair_deflection_m: (T, F, O) per-pair displacement magnitude.
        separation_m: (T,) formation radius R.
        active_obstacle: (T,) index of the obstacle nearest to the leader (-1: none).
        waypoint_index: (T,) leader's current waypoint.
        stale: (T,) bool, poses were stale and the swarm held position.
        angles_rad: (F,) formation angles.
        obstacle_names, obstacle_kinds: (O,) names and classes.
    """

    t_s: np.ndarray
    pos_m: np.ndarray
    vel_m_s: np.ndarray
    measured_pos_m: np.ndarray
    setpoints_m: np.ndarray
    obstacle_xy_m: np.ndarray
    human_mode: np.ndarray
    deflection_m: np.ndarray
    pair_deflection_m: np.ndarray
    separation_m: np.ndarray
    active_obstacle: np.ndarray
    waypoint_index: np.ndarray
    stale: np.ndarray
    angles_rad: np.ndarray
    obstacle_names: tuple[str, ...]
    obstacle_kinds: tuple[str, ...]

    def __post_init__(self) -> None:
        t = np.shape(self.t_s)
        if len(t) != 1:
            raise field_error("FlightLog", "t_s", t, "must have shape (T,)")
        (steps,) = t
        n = np.shape(self.pos_m)[1] if np.ndim(self.pos_m) == 3 else -1
        f, o = n - 1, len(self.obstacle_names)
        expected = {
            "pos_m": (steps, n, 3),
            "vel_m_s": (steps, n, 3),
            "measured_pos_m": (steps, n, 3),
            "setpoints_m": (steps, n, 3),
            "obstacle_xy_m": (steps, o, 2),
            "human_mode": (steps, f),
            "deflection_m": (steps, f, 2),
            "pair_deflection_m": (steps, f, o),
            "separation_m": (steps,),
            "active_obstacle": (steps,),
            "waypoint_index": (steps,),
            "stale": (steps,),
            "angles_rad": (f,),
        }
        for name, shape in expected.items():
            if np.shape(getattr(self, name)) != shape:
                raise field_error(
                    "FlightLog", name, np.shape(getattr(self, name)), f"must have shape {shape}"
                )
        if len(self.obstacle_kinds) != o:
            raise field_error("FlightLog", "obstacle_kinds", self.obstacle_kinds, f"must name {o} obstacles")

    @property
    def num_steps(self) -> int:
        """T, the number of control steps recorded."""
        return int(self.t_s.shape[0])

    def speeds_m_s(self) -> np.ndarray:
        """(T, N) horizontal speed of every drone."""
        return np.hypot(self.vel_m_s[..., 0], self.vel_m_s[..., 1])


def _finite_or_none(value: float) -> float | None:
    return float(value) if value is not None and math.isfinite(value) else None


def _per_class(kinds: tuple[str, ...], values: dict[str, float | None]) -> dict[str, float | None]:
    return {k: values.get(k) for k in sorted(set(kinds))}


def distances_over_time(log: FlightLog, field: ObstacleField) -> np.ndarray:
    """(T, N, O) surface distance of every drone to every obstacle at every step."""
    if field.num_obstacles == 0 or log.num_steps == 0:
        return np.zeros((log.num_steps, log.pos_m.shape[1], field.num_obstacles))
    dist, _ = field.query_batched(log.pos_m[..., :2], log.obstacle_xy_m)
    return dist


def compute_flight_metrics(
    log: FlightLog,
    field: ObstacleField,
    deflection_radius_m: np.ndarray,
    drone_radius_m: float,
    *,
    success: bool,
    failure_reason: str | None,
    time_to_goal_s: float | None,
    collisions: list[CollisionEvent],
    goal_m: np.ndarray,
) -> dict[str, object]:
    """Reduce a flight to its metrics (a JSON-ready mapping; see the module docstring for definitions).

    Args:
        log: the flight record.
        field: obstacle geometry (same obstacle order as the log).
        deflection_radius_m: (O,) ``d_def`` of each obstacle.
        drone_radius_m: body radius.
        success, failure_reason, time_to_goal_s: outcome of the flight.
        collisions: contact onsets reported by the backend.
        goal_m: (2,) mission goal.
    """
    kinds = field.kinds
    t_steps, n = log.pos_m.shape[:2]
    dist = distances_over_time(log, field) - drone_radius_m  # (T, N, O) body gaps
    speed = log.speeds_m_s()
    min_clear, follower_clear, speed_near, leader_near, max_defl = {}, {}, {}, {}, {}
    d_def = np.asarray(deflection_radius_m, float).reshape(-1)
    for kind in sorted(set(kinds)):
        cols = np.array([i for i, k in enumerate(kinds) if k == kind])
        gaps = dist[:, :, cols]
        if gaps.size:
            min_clear[kind] = _finite_or_none(gaps.min())
            follower_clear[kind] = _finite_or_none(gaps[:, 1:].min()) if n > 1 else None
        near = (gaps + drone_radius_m < d_def[cols]).any(axis=2)  # (T, N) inside a deflection radius
        if n > 1 and near[:, 1:].any():
            speed_near[kind] = float(speed[:, 1:][near[:, 1:]].mean())
        if near[:, 0].any():
            leader_near[kind] = float(speed[:, 0][near[:, 0]].mean())
        if n > 1 and log.pair_deflection_m.size:
            max_defl[kind] = float(log.pair_deflection_m[:, :, cols].max())
    if n > 1 and t_steps:
        diff = log.pos_m[:, :, None, :2] - log.pos_m[:, None, :, :2]
        pair = np.hypot(diff[..., 0], diff[..., 1])
        iu = np.triu_indices(n, 1)
        min_inter = float(pair[:, iu[0], iu[1]].min())
        unit = formation_offsets_m(log.angles_rad, 1.0)[:, :2]
        offsets = log.separation_m[:, None, None] * unit[None]  # (T, F, 2)
        err = log.pos_m[:, 1:, :2] - (log.pos_m[:, :1, :2] + offsets)
        formation_rms = float(np.sqrt((err**2).sum(axis=2).mean()))
    else:
        min_inter, formation_rms = None, None
    leader_xy = log.pos_m[:, 0, :2]
    leader_len = float(np.hypot(*np.diff(leader_xy, axis=0).T).sum()) if t_steps > 1 else 0.0
    goal_err = float(np.hypot(*(leader_xy[-1] - np.asarray(goal_m)[:2]))) if t_steps else None
    switches = int(np.count_nonzero(np.diff(log.human_mode.astype(int), axis=0))) if t_steps > 1 else 0
    return {
        "success": bool(success),
        "failure_reason": failure_reason,
        "time_to_goal_s": time_to_goal_s,
        "flight_time_s": float(log.t_s[-1]) if t_steps else 0.0,
        "collisions": len(collisions),
        "collision_events": [c.to_dict() for c in collisions],
        "min_clearance_m": _per_class(kinds, min_clear),
        "follower_min_clearance_m": _per_class(kinds, follower_clear),
        "min_inter_drone_m": min_inter,
        "follower_speed_near_m_s": _per_class(kinds, speed_near),
        "leader_speed_near_m_s": _per_class(kinds, leader_near),
        "follower_mean_speed_m_s": float(speed[:, 1:].mean()) if n > 1 and t_steps else None,
        "leader_mean_speed_m_s": float(speed[:, 0].mean()) if t_steps else None,
        "leader_max_speed_m_s": float(speed[:, 0].max()) if t_steps else None,
        "formation_error_rms_m": formation_rms,
        "max_deflection_m": _per_class(kinds, max_defl),
        "human_mode_fraction": float(log.human_mode.mean()) if log.human_mode.size else 0.0,
        "impedance_switches": switches,
        "stale_steps": int(np.count_nonzero(log.stale)),
        "leader_path_length_m": leader_len,
        "goal_error_m": goal_err,
    }
