"""The record of one flight and the metrics computed from it.

A :class:`FlightLog` holds one row per control step (T rows): time, the true drone states (measured ones when
the backend has no ground truth), setpoints, obstacle centres and the controller's internal signals. Drone 0
is the leader. :func:`compute_flight_metrics` reduces it to a JSON-ready mapping; per-class values are keyed
by obstacle class and are None where the class never came into play.

Definitions (all distances horizontal, at flight altitude):

* clearance: surface distance from a drone's centre to an obstacle footprint minus the drone radius (the gap
  between the bodies; negative = contact);
* ``follower_speed_near_m_s[c]``: mean follower speed over the samples *in transit* (before the leader
  reached the goal; every sample when it did not) where the follower is inside the deflection radius (surface
  distance ``< d_def``) of an obstacle of class ``c``: the speed at which the swarm passes obstacles, the
  paper's figure. ``follower_speed_near_all_m_s[c]``: the same over every sample, including the followers'
  slow settling into slots inside deflection radii at the goal. ``follower_speed_passing_m_s[c]``: the
  in-transit figure without the start and the arrival, over the samples where the follower is at least
  ``passing_margin_m`` from where it started and the leader at least as far from the goal (many scenes start or
  end inside a deflection radius, where the swarm accelerates from rest or brakes; the paper reads its speeds
  off velocity-coloured paths past the obstacles). ``leader_speed_near_m_s``, ``leader_speed_near_all_m_s``
  and ``leader_speed_passing_m_s`` are the leader's;
* ``formation_error_rms_m``: RMS over time and followers of ``|x_j - (x_L + r_j)|`` with ``r_j`` on the circle
  of the radius in use at that step;
* ``formation_error_open_rms_m``: the same RMS over the samples where the follower and its slot are both
  outside every obstacle's deflection radius (open space); ``formation_error_max_outside_deflection_m``: the
  largest error over the samples where the follower is outside every deflection radius;
  ``formation_error_max_en_route_m``: the same before the goal, over the samples before the leader's arrival
  with the leader at least ``goal_zone_m`` from the goal (nearer, the swarm takes its goal slots, which may
  leave the paper's circle on purpose: turned clear of a walker's lane, or assigned free spots);
  ``formation_error_open_rms_en_route_m``: the open-space RMS over those en-route samples only;
* ``max_deflection_m[c]``: largest obstacle-impedance displacement caused by an obstacle of class ``c``;
* ``max_setpoint_step_m``: (N,) largest distance between two consecutive setpoints sent to each drone;
* ``drones``: one entry per drone (0 = leader) with ``arrived``, ``final_error_m`` (leader: to the goal,
  follower: to its slot, at the end, from the measured positions the success rule reads; the slot moved by
  the drone--obstacle impedance where it lies inside an obstacle's deflection radius, the paper's
  ``x_j + u``) and ``reason`` (None when arrived): ``"collision"``
  (the drone was in a contact), ``"not_at_goal"`` (leader), ``"stalled"`` (a follower slower than the stall
  speed over the last stall time, away from its slot; ``near_obstacle`` names the obstacle nearest to it)
  or ``"not_in_slot"`` (still on its way); ``failed_drones`` lists the entries that did not arrive.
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


def transit_mask(t_s: np.ndarray, leader_time_to_goal_s: float | None) -> np.ndarray:
    """(T,) bool: the swarm is in transit, before the leader reached the goal (every step when it did not)."""
    t = np.asarray(t_s, float)
    if leader_time_to_goal_s is None:
        return np.ones(t.shape, bool)
    return t < float(leader_time_to_goal_s)


def _away_from_start_and_goal(log: FlightLog, goal_m: np.ndarray, margin_m: float) -> np.ndarray:
    """(T, N) bool: the drone is ``margin_m`` from where it started and the leader as far from the goal."""
    if log.num_steps == 0:
        return np.zeros(log.pos_m.shape[:2], bool)
    xy = log.pos_m[..., :2]
    from_start = np.hypot(*np.moveaxis(xy - xy[:1], -1, 0))  # (T, N)
    to_goal = np.hypot(*(xy[:, 0] - np.asarray(goal_m, float)[:2]).T)  # (T,)
    return (from_start >= margin_m) & (to_goal >= margin_m)[:, None]


def slot_errors_m(
    pos_m: np.ndarray,
    angles_rad: np.ndarray,
    radius_m: float | np.ndarray,
    deflection_m: np.ndarray | None = None,
) -> np.ndarray:
    """Distance of each follower from its formation slot around the leader.

    Args:
        pos_m: (N, 2+) or (T, N, 2+) drone positions, leader first.
        angles_rad: (F,) formation angles, F = N - 1.
        radius_m: formation radius R, a scalar or (T,).
        deflection_m: optional (F, 2) or (T, F, 2) drone--obstacle impedance displacement of each slot (the
            paper's ``x_j + u``: a slot inside an obstacle's deflection radius is moved by it).

    Returns:
        (F,) or (T, F) distances ``|x_j - (x_L + R (cos theta_j, sin theta_j) + u_j)|`` in metres.
    """
    pos = np.asarray(pos_m, float)
    unit = formation_offsets_m(angles_rad, 1.0)[:, :2]
    r = np.asarray(radius_m, float)
    slots = pos[..., :1, :2] + r[..., None, None] * unit
    if deflection_m is not None:
        slots = slots + np.asarray(deflection_m, float)[..., :2]
    return np.linalg.norm(pos[..., 1:, :2] - slots, axis=-1)


def drone_outcomes(
    log: FlightLog,
    field: ObstacleField,
    collisions: list[CollisionEvent],
    goal_m: np.ndarray,
    goal_tolerance_m: float,
    slot_tolerance_m: float,
    stall_speed_m_s: float,
    stall_time_s: float,
) -> list[dict[str, object]]:
    """Per-drone arrival and, for those that did not arrive, why (see the module docstring)."""
    t_steps, n = log.pos_m.shape[:2]
    if t_steps == 0:
        return [
            {
                "drone": i,
                "role": "leader" if i == 0 else "follower",
                "arrived": False,
                "final_error_m": None,
                "reason": "not_at_goal" if i == 0 else "not_in_slot",
            }
            for i in range(n)
        ]
    in_contact = {c.drone for c in collisions} | {int(c.other) for c in collisions if c.kind == "drone"}
    seen = log.measured_pos_m[-1]  # what the success rule reads: the positions the controller saw
    final = np.concatenate(
        [
            [float(np.hypot(*(seen[0, :2] - np.asarray(goal_m, float)[:2])))],
            slot_errors_m(seen, log.angles_rad, log.separation_m[-1], log.deflection_m[-1]),
        ]
    )
    recent = log.t_s >= log.t_s[-1] - stall_time_s
    long_enough = log.t_s[-1] - log.t_s[0] >= stall_time_s
    slow = (log.speeds_m_s()[recent] < stall_speed_m_s).all(axis=0) & long_enough  # (N,)
    out: list[dict[str, object]] = []
    for i in range(n):
        tolerance = goal_tolerance_m if i == 0 else slot_tolerance_m
        entry: dict[str, object] = {
            "drone": i,
            "role": "leader" if i == 0 else "follower",
            "arrived": bool(final[i] <= tolerance and i not in in_contact),
            "final_error_m": float(final[i]),
            "reason": None,
        }
        if i in in_contact:
            entry["reason"] = "collision"
        elif final[i] > tolerance:
            entry["reason"] = "not_at_goal" if i == 0 else ("stalled" if slow[i] else "not_in_slot")
            if field.num_obstacles:
                dist, _ = field.query(log.pos_m[-1, i : i + 1, :2], log.obstacle_xy_m[-1])
                j = int(np.argmin(dist[0]))
                entry["near_obstacle"] = field.obstacles[j].name
                entry["near_obstacle_clearance_m"] = float(dist[0, j])
        out.append(entry)
    return out


def distances_over_time(log: FlightLog, field: ObstacleField) -> np.ndarray:
    """(T, N, O) surface distance of every drone to every obstacle at every step."""
    if field.num_obstacles == 0 or log.num_steps == 0:
        return np.zeros((log.num_steps, log.pos_m.shape[1], field.num_obstacles))
    dist, _ = field.query_batched(log.pos_m[..., :2], log.obstacle_xy_m)
    return dist


def max_setpoint_step_m(setpoints_m: np.ndarray) -> np.ndarray:
    """(N,) largest distance between two consecutive rows of the (T, N, 3) setpoints, per drone (0 if T < 2)."""
    sp = np.asarray(setpoints_m, float)
    if sp.shape[0] < 2:
        return np.zeros(sp.shape[1])
    return np.linalg.norm(np.diff(sp, axis=0), axis=2).max(axis=0)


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
    goal_tolerance_m: float = 0.10,
    slot_tolerance_m: float = 0.15,
    stall_speed_m_s: float = 0.05,
    stall_time_s: float = 1.5,
    leader_time_to_goal_s: float | None = None,
    passing_margin_m: float = 1.0,
    goal_zone_m: float = 1.5,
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
        goal_tolerance_m, slot_tolerance_m: arrival tolerances of the leader and of the followers.
        stall_speed_m_s, stall_time_s: what counts as a stalled follower.
        leader_time_to_goal_s: when the leader reached the goal (None: it did not).
        passing_margin_m: distance from the start and the goal left out of the passing speeds.
        goal_zone_m: distance from the goal left out of the en-route formation error.
    """
    kinds = field.kinds
    t_steps, n = log.pos_m.shape[:2]
    dist = distances_over_time(log, field) - drone_radius_m  # (T, N, O) body gaps
    speed = log.speeds_m_s()
    min_clear, follower_clear, max_defl = {}, {}, {}
    speed_near, leader_near, speed_near_all, leader_near_all = {}, {}, {}, {}
    speed_passing, leader_passing = {}, {}
    transit = transit_mask(log.t_s, leader_time_to_goal_s)  # (T,)
    passing = transit[:, None] & _away_from_start_and_goal(log, goal_m, passing_margin_m)  # (T, N)
    d_def = np.asarray(deflection_radius_m, float).reshape(-1)
    for kind in sorted(set(kinds)):
        cols = np.array([i for i, k in enumerate(kinds) if k == kind])
        gaps = dist[:, :, cols]
        if gaps.size:
            min_clear[kind] = _finite_or_none(gaps.min())
            follower_clear[kind] = _finite_or_none(gaps[:, 1:].min()) if n > 1 else None
        near = (gaps + drone_radius_m < d_def[cols]).any(axis=2)  # (T, N) inside a deflection radius
        for mask, follower_out, leader_out in (
            (near, speed_near_all, leader_near_all),
            (near & transit[:, None], speed_near, leader_near),
            (near & passing, speed_passing, leader_passing),
        ):
            if n > 1 and mask[:, 1:].any():
                follower_out[kind] = float(speed[:, 1:][mask[:, 1:]].mean())
            if mask[:, 0].any():
                leader_out[kind] = float(speed[:, 0][mask[:, 0]].mean())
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
        err2 = (err**2).sum(axis=2)  # (T, F)
        formation_rms = float(np.sqrt(err2.mean()))
        outside = ~(dist[:, 1:] + drone_radius_m < d_def).any(axis=2)  # (T, F) follower in open space
        if field.num_obstacles:
            slots = log.pos_m[:, :1, :2] + offsets
            slot_dist, _ = field.query_batched(slots, log.obstacle_xy_m)
            open_space = outside & ~(slot_dist < d_def).any(axis=2)
        else:
            open_space = outside
        open_rms = float(np.sqrt(err2[open_space].mean())) if open_space.any() else None
        outside_max = float(np.sqrt(err2[outside].max())) if outside.any() else None
        to_goal = np.hypot(*(log.pos_m[:, 0, :2] - np.asarray(goal_m, float)[:2]).T)  # (T,)
        en_route = outside & (transit & (to_goal >= goal_zone_m))[:, None]
        en_route_max = float(np.sqrt(err2[en_route].max())) if en_route.any() else None
        open_en_route = open_space & en_route
        open_en_route_rms = float(np.sqrt(err2[open_en_route].mean())) if open_en_route.any() else None
    else:
        min_inter, formation_rms, open_rms, outside_max, en_route_max = None, None, None, None, None
        open_en_route_rms = None
    drones = drone_outcomes(
        log, field, collisions, goal_m, goal_tolerance_m, slot_tolerance_m, stall_speed_m_s, stall_time_s
    )
    leader_xy = log.pos_m[:, 0, :2]
    leader_len = float(np.hypot(*np.diff(leader_xy, axis=0).T).sum()) if t_steps > 1 else 0.0
    goal_err = float(np.hypot(*(leader_xy[-1] - np.asarray(goal_m)[:2]))) if t_steps else None
    switches = int(np.count_nonzero(np.diff(log.human_mode.astype(int), axis=0))) if t_steps > 1 else 0
    return {
        "success": bool(success),
        "failure_reason": failure_reason,
        "time_to_goal_s": time_to_goal_s,
        "leader_time_to_goal_s": leader_time_to_goal_s,
        "flight_time_s": float(log.t_s[-1]) if t_steps else 0.0,
        "collisions": len(collisions),
        "collision_events": [c.to_dict() for c in collisions],
        "drone_contacts": sum(1 for c in collisions if c.kind == "drone"),
        "obstacle_contacts": sum(1 for c in collisions if c.kind != "drone"),
        "drones": drones,
        "failed_drones": [d for d in drones if not d["arrived"]],
        "min_clearance_m": _per_class(kinds, min_clear),
        "follower_min_clearance_m": _per_class(kinds, follower_clear),
        "min_inter_drone_m": min_inter,
        "follower_speed_near_m_s": _per_class(kinds, speed_near),
        "leader_speed_near_m_s": _per_class(kinds, leader_near),
        "follower_speed_near_all_m_s": _per_class(kinds, speed_near_all),
        "leader_speed_near_all_m_s": _per_class(kinds, leader_near_all),
        "follower_speed_passing_m_s": _per_class(kinds, speed_passing),
        "leader_speed_passing_m_s": _per_class(kinds, leader_passing),
        "follower_mean_speed_m_s": float(speed[:, 1:].mean()) if n > 1 and t_steps else None,
        "leader_mean_speed_m_s": float(speed[:, 0].mean()) if t_steps else None,
        "leader_max_speed_m_s": float(speed[:, 0].max()) if t_steps else None,
        "formation_error_rms_m": formation_rms,
        "formation_error_open_rms_m": open_rms,
        "formation_error_max_outside_deflection_m": outside_max,
        "formation_error_max_en_route_m": en_route_max,
        "formation_error_open_rms_en_route_m": open_en_route_rms,
        "max_deflection_m": _per_class(kinds, max_defl),
        "max_setpoint_step_m": max_setpoint_step_m(log.setpoints_m).tolist(),
        "human_mode_fraction": float(log.human_mode.mean()) if log.human_mode.size else 0.0,
        "impedance_switches": switches,
        "stale_steps": int(np.count_nonzero(log.stale)),
        "leader_path_length_m": leader_len,
        "goal_error_m": goal_err,
    }
