"""People who move: constant-velocity tracking, predicted closest approach, TTC repulsion, yielding, speed limits.

This layer sits on top of the paper's laws (APF tracking, formation and obstacle impedance), which only see where
an obstacle *is*. A person walking at 1-1.5 m/s covers the formation's width in well under a second, so the
swarm also reacts to where a person is *going*:

* **tracking** (:class:`~impedance_diffusion.control.people.tracks.ObstacleTracks`): each obstacle's velocity
  from the centres the backend reports (no ground-truth velocity), or the camera tracker's; an obstacle is a
  *walker* while its tracked speed exceeds ``tracks.MOVING_SPEED_M_S``;
* **closest approach** (:func:`closest_approach`): with both the drone and the person moving at constant
  velocity, the time ``t* = clip(-p.w / |w|^2, 0, horizon)`` of their smallest distance and that distance
  (``p``: drone minus person, ``w``: drone velocity minus person velocity);
* **TTC repulsion** (:func:`ttc_repulsion`, velocity-obstacle style): a velocity added to the leader's APF
  command, pointing from the person's predicted position to the drone's at ``t*`` (away from the predicted
  closest approach), of magnitude ``gain * (s_req - s*) / max(t*, TTC_FLOOR_S)`` when the predicted surface
  separation ``s*`` falls below ``s_req = min_separation_m + TTC_BUFFER_M``: the sooner the approach, the
  stronger the push;
* **yielding** (:func:`choose_safe_velocity`): a velocity is *safe* when the predicted separation from every
  walker over the horizon stays at least ``min_separation_m`` (or, for a drone already closer, does not
  shrink). When the desired velocity is not safe, the drone yields: it takes the safe candidate nearest to the
  desired velocity among slower versions of it, slight turns, hovering and backing off along the path; when no
  candidate is safe, the one with the largest predicted separation. It never flies into a walker's predicted
  path;
* **speed near a class** (:func:`speed_cap_m_s`): each class may carry a speed limit with an influence radius
  (the database's ``max_speed_near_m_s`` and ``speed_limit_radius_m``): a drone within the radius of the
  class's surface flies at most that fast, and outside it at most ``sqrt(limit^2 + 2 a (d - radius))``, the
  speed from which it can still brake to the limit at ``a =`` :data:`SPEED_CAP_BRAKING_M_S2` by the radius
  (speed-and-separation monitoring in the spirit of ISO/TS 15066).

Everything here is a pure function of arrays.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from impedance_diffusion.control.approach import approach_speed_m_s, limit_approach, limit_speed, scale_within
from impedance_diffusion.control.drone import DroneModel
from impedance_diffusion.control.people.gap_acceptance import GapAcceptanceConfig
from impedance_diffusion.control.people.lane_slots import LaneSlotConfig
from impedance_diffusion.validation import (
    check_bool,
    check_fields,
    check_instance,
    check_positive,
)

#: ``gain`` of the TTC repulsion, in m/s per (m/s) of separation deficit rate.
TTC_GAIN_M_PER_S = 1.0
#: The TTC repulsion starts this much above ``PeopleConfig.min_separation_m`` (m).
TTC_BUFFER_M = 0.25
#: ``t*`` is floored at this in the repulsion: a finite push at an approach happening now (s).
TTC_FLOOR_S = 0.25
#: Largest TTC repulsion (m/s).
MAX_REPULSION_M_S = 1.5


#: Deceleration the speed cap assumes outside a class's influence radius (m/s^2).
SPEED_CAP_BRAKING_M_S2 = 1.5
#: A yield candidate keeps this surface distance from the other (static) obstacles over
#: :data:`STATIC_HORIZON_S` (or does not come closer, if already closer), m.
STATIC_CLEARANCE_M = 0.15
#: Look-ahead of that check (tangent-line approximation of each surface), s.
STATIC_HORIZON_S = 0.5
#: When no yield candidate is safe from the walkers with :data:`STATIC_CLEARANCE_M` (a drone caught between a
#: person's path and a chair), the candidates are checked again with this smaller clearance: a drone comes
#: closer to a static obstacle rather than meet a person (m).
STATIC_CLEARANCE_MIN_M = 0.08


@dataclass(frozen=True)
class PeopleConfig:
    """Settings of the people layer (its filter and yield-check constants are the module constants above).

    Attributes:
        enabled: apply the layer (False: the paper's laws alone); default True.
        speed_limits: apply the per-class speed limits near obstacles (with ``enabled``): a class's limit
            bounds each drone's own velocity component towards the obstacle (:func:`limit_approach_speed`;
            speed and separation monitoring), while the drone's speed within the radius stays at most
            ``yield_speed_m_s`` (passing beside a person or crossing behind one is not slowed to the approach
            limit; each drone is limited by its own distances); default True. Capping the speed itself
            instead was measured and not kept (``docs/benchmarks.md``).
        horizon_s: prediction horizon of the constant-velocity model, s; default 1.5.
        min_separation_m: required surface distance from a drone's centre to a walker's footprint, m; default
            0.35, Table I's 0.30 m person clearance (``min_clearance_m``) plus the drone's 0.05 m radius. The
            controller keeps the larger of this and what its parameter table asks of its people
            (:meth:`~impedance_diffusion.control.obstacles.ObstacleTable.person_keep_m`), so raising the
            person clearance in the table raises it here. 0.30 was measured against 0.35
            (``docs/benchmarks.md``).
        yield_speed_m_s: a yield may move this fast even where a class's speed limit is lower (getting out of
            a person's way is not slowed to the approach limit), m/s; default 1.0.
        lane_slots: near the goal, the formation turns so its slots keep clear of people's lanes
            (:mod:`~impedance_diffusion.control.people.lane_slots`).
        gap_acceptance: a drone that must cross a walker's lane waits outside it and crosses when the
            prediction leaves a gap (:mod:`~impedance_diffusion.control.people.gap_acceptance`).
        space_time: the leader flies a plan over space and time among the people, in place of its TTC
            repulsion and gap acceptance while nobody walks at 1.2 m/s or faster; its yield stays as the last
            check (:mod:`~impedance_diffusion.control.people.space_time`); default True.
    """

    enabled: bool = True
    speed_limits: bool = True
    horizon_s: float = 1.5
    min_separation_m: float = 0.35
    yield_speed_m_s: float = 1.0
    lane_slots: LaneSlotConfig = field(default_factory=LaneSlotConfig)
    space_time: bool = True
    gap_acceptance: GapAcceptanceConfig = field(default_factory=GapAcceptanceConfig)

    def __post_init__(self) -> None:
        check_fields(self, check_bool, ("enabled", "speed_limits"))
        check_fields(self, check_positive, ("horizon_s", "min_separation_m", "yield_speed_m_s"))
        check_fields(self, check_instance, ("lane_slots",), LaneSlotConfig)
        check_fields(self, check_bool, ("space_time",))
        check_fields(self, check_instance, ("gap_acceptance",), GapAcceptanceConfig)


def closest_approach(
    rel_pos_m: np.ndarray, rel_vel_m_s: np.ndarray, horizon_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Time and relative position of the closest approach under constant velocities.

    Args:
        rel_pos_m: (..., 2) drone position minus person position now.
        rel_vel_m_s: (..., 2) drone velocity minus person velocity.
        horizon_s: the approach is searched in ``[0, horizon_s]``.

    Returns:
        ``(t_star_s, rel_at_star_m)``: (...,) time of the smallest distance and (..., 2) the relative position
        then.
    """
    p = np.asarray(rel_pos_m, float)
    w = np.asarray(rel_vel_m_s, float)
    ww = (w * w).sum(axis=-1)
    t = np.where(ww > 1e-12, -(p * w).sum(axis=-1) / np.maximum(ww, 1e-12), 0.0)
    t = np.clip(t, 0.0, horizon_s)
    return t, p + w * t[..., None]


def predicted_separation_m(
    drone_xy_m: np.ndarray,
    drone_vel_m_s: np.ndarray,
    person_xy_m: np.ndarray,
    person_vel_m_s: np.ndarray,
    person_radius_m: np.ndarray,
    horizon_s: float,
) -> np.ndarray:
    """Smallest predicted surface distance between drones and walkers over the horizon.

    Args:
        drone_xy_m: (D, 2) drone positions; drone_vel_m_s: (K, D, 2) candidate velocities (K candidates) or
            (D, 2).
        person_xy_m, person_vel_m_s: (P, 2) walker centres and velocities.
        person_radius_m: (P,) footprint radius of each walker.
        horizon_s: prediction horizon.

    Returns:
        (K, D, P) (or (D, P)) separations: centre distance at closest approach minus the walker's radius.
    """
    v = np.asarray(drone_vel_m_s, float)
    p = np.asarray(drone_xy_m, float)[..., :, None, :2] - np.asarray(person_xy_m, float)[None, :, :]
    w = v[..., :, None, :] - np.asarray(person_vel_m_s, float)[None, :, :]
    _, rel = closest_approach(np.broadcast_to(p, w.shape), w, horizon_s)
    return np.hypot(rel[..., 0], rel[..., 1]) - np.asarray(person_radius_m, float)


def ttc_repulsion(
    drone_xy_m: np.ndarray,
    drone_vel_m_s: np.ndarray,
    person_xy_m: np.ndarray,
    person_vel_m_s: np.ndarray,
    person_radius_m: np.ndarray,
    config: PeopleConfig,
) -> np.ndarray:
    """(2,) velocity pushing one drone away from the predicted closest approach of every walker.

    See the module docstring: per walker ``gain * (s_req - s*) / max(t*, TTC_FLOOR_S)`` along the direction
    from the walker to the drone at ``t*`` (perpendicular to the relative velocity, on the drone's side, when the
    predicted positions coincide), summed and limited to :data:`MAX_REPULSION_M_S`.

    Args:
        drone_xy_m, drone_vel_m_s: (2,) the drone's position and velocity.
        person_xy_m, person_vel_m_s: (P, 2) walker centres and velocities.
        person_radius_m: (P,) walker radii.
        config: settings.
    """
    if np.asarray(person_xy_m).size == 0:
        return np.zeros(2)
    p = np.asarray(drone_xy_m, float)[:2] - np.asarray(person_xy_m, float).reshape(-1, 2)
    w = np.asarray(drone_vel_m_s, float)[:2] - np.asarray(person_vel_m_s, float).reshape(-1, 2)
    t, rel = closest_approach(p, w, config.horizon_s)
    dist = np.hypot(rel[:, 0], rel[:, 1])
    sep = dist - np.asarray(person_radius_m, float).reshape(-1)
    deficit = config.min_separation_m + TTC_BUFFER_M - sep
    active = deficit > 0
    if not active.any():
        return np.zeros(2)
    side = np.stack([-w[:, 1], w[:, 0]], axis=1)  # perpendicular to the relative motion
    side *= np.where((side * p).sum(axis=1) >= 0, 1.0, -1.0)[:, None]
    side /= np.maximum(np.hypot(side[:, 0], side[:, 1]), 1e-9)[:, None]
    direction = np.where((dist > 1e-6)[:, None], rel / np.maximum(dist, 1e-9)[:, None], side)
    magnitude = TTC_GAIN_M_PER_S * np.maximum(deficit, 0.0) / np.maximum(t, TTC_FLOOR_S)
    total = (np.where(active, magnitude, 0.0)[:, None] * direction).sum(axis=0)
    norm = float(np.hypot(total[0], total[1]))
    if norm > MAX_REPULSION_M_S:
        total *= MAX_REPULSION_M_S / norm
    return total


def yield_candidates(
    desired_m_s: np.ndarray,
    back_dir: np.ndarray | None,
    away_dirs: np.ndarray | None = None,
    side_dirs: np.ndarray | None = None,
) -> np.ndarray:
    """(K, 2) velocities tried when the desired one is unsafe, the desired velocity first.

    Slower versions of it (3/4, 1/2, 1/4), turns of +-30, +-60 and +-90 degrees at full and half speed,
    hovering, backing off along ``back_dir`` (a unit vector, e.g. back along the path) at 0.2-1.2 m/s, and
    moving along each of the (P, 2) unit ``away_dirs`` (away from each walker) at 0.3-1.2 m/s, and stepping
    out of each walker's lane along the (P, 2) unit ``side_dirs`` (perpendicular to its walk, on the drone's
    side) at 0.3-1.2 m/s: a drone that can only back away keeps its distance from a person walking at it at
    up to 1.2 m/s (the back-off was capped at 0.6 m/s and the move away at 0.9 m/s before,
    ``docs/benchmarks.md``).
    """
    v = np.asarray(desired_m_s, float)[:2]
    out = [v * s for s in (1.0, 0.75, 0.5, 0.25)]
    for deg in (30.0, -30.0, 60.0, -60.0, 90.0, -90.0):
        a = np.deg2rad(deg)
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        out += [rot @ v, 0.5 * (rot @ v)]
    out.append(np.zeros(2))
    if back_dir is not None:
        b = np.asarray(back_dir, float)[:2]
        out += [b * s for s in (0.2, 0.4, 0.6, 0.9, 1.2)]
    if away_dirs is not None:
        for d in np.asarray(away_dirs, float).reshape(-1, 2):
            out += [d * s for s in (0.3, 0.6, 0.9, 1.2)]
    if side_dirs is not None:
        for d in np.asarray(side_dirs, float).reshape(-1, 2):
            out += [d * s for s in (0.3, 0.6, 0.9, 1.2)]
    return np.array(out)


def required_separation_m(now_m: np.ndarray, config: PeopleConfig) -> np.ndarray:
    """The separation a velocity must keep from each walker (centre to surface, same shape as ``now_m``):
    ``min_separation_m``, or the separation ``now_m`` the drone has, where already less."""
    return np.minimum(config.min_separation_m, np.asarray(now_m, float) - 1e-3)


def choose_safe_velocity(
    drone_xy_m: np.ndarray,
    desired_m_s: np.ndarray,
    person_xy_m: np.ndarray,
    person_vel_m_s: np.ndarray,
    person_radius_m: np.ndarray,
    config: PeopleConfig,
    back_dir: np.ndarray | None = None,
    candidates_m_s: np.ndarray | None = None,
    static_dist_m: np.ndarray | None = None,
    static_normal: np.ndarray | None = None,
    max_speed_m_s: float | None = None,
    static_gap_m: Callable[[np.ndarray], np.ndarray] | None = None,
    drone_vel_m_s: np.ndarray | None = None,
    accel_m_s2: float = DroneModel.braking_m_s2,
) -> tuple[np.ndarray, bool]:
    """The yield decision for one drone: the desired (2,) velocity if safe, else the best safe candidate.

    A velocity is safe when, over ``horizon_s``, the predicted separation from every walker stays at least
    ``min_separation_m``, or at least the current separation for a walker already closer than that.

    Args:
        drone_xy_m: (2,) or (E, 2) positions of the drone to check (E points, e.g. the measured drone and its
            reference: a velocity must be safe from all of them).
        desired_m_s: (2,) desired velocity.
        person_xy_m, person_vel_m_s: (P, 2) walker centres and velocities.
        person_radius_m: (P,) walker radii.
        config: settings.
        back_dir: unit (2,) direction to back off along (None: no back-off candidates).
        candidates_m_s: (K, 2) candidates instead of :func:`yield_candidates` (the first is the desired one).
        static_dist_m, static_normal: (S,) surface distances and (S, 2) outward normals of the static
            obstacles at the drone: a yield candidate that would bring it within :data:`STATIC_CLEARANCE_M` of one
            of them in ``static_horizon_s`` is refused (the desired velocity is the planner's business).
        max_speed_m_s: every candidate, the desired one included, is checked scaled down to this speed (the
            speed it will actually be flown at: a desired velocity faster than the drone flies would pass a
            walker sooner than it can). A safe desired velocity is returned as it was given; the other
            candidates are returned scaled.
        static_gap_m: maps (N, 2) points to their (N,) smallest surface distance from the static obstacles.
            When given (with ``drone_vel_m_s``), it replaces the tangent-line check: a candidate is refused
            when its stopping trajectory from any of the points (:func:`stopping_trajectories_m`: the drone's
            momentum, the candidate held ``static_horizon_s``, braking to rest) comes within
            :data:`STATIC_CLEARANCE_M` of a static obstacle (or closer than the drone is now); the desired
            velocity gets no exemption, and with no candidate left the one with the largest smaller margin
            (walkers, static obstacles) is taken.
        drone_vel_m_s: (2,) the drone's measured velocity.
        accel_m_s2: acceleration the stopping trajectories change the drone's velocity with (the drone's
            braking deceleration, :class:`~impedance_diffusion.control.drone.DroneModel`).

    Returns:
        ``(velocity, yielded)``: the chosen (2,) velocity and whether it differs from the desired one.
    """
    desired = np.asarray(desired_m_s, float)[:2]
    if np.asarray(person_xy_m).size == 0:
        return desired.copy(), False
    points = np.asarray(drone_xy_m, float).reshape(-1, 2)
    if candidates_m_s is None:
        away = points[0][None, :] - np.asarray(person_xy_m, float).reshape(-1, 2)
        away /= np.maximum(np.hypot(away[:, 0], away[:, 1]), 1e-9)[:, None]
        walk = np.asarray(person_vel_m_s, float).reshape(-1, 2)
        side = np.stack([-walk[:, 1], walk[:, 0]], axis=1)
        side /= np.maximum(np.hypot(side[:, 0], side[:, 1]), 1e-9)[:, None]
        side *= np.where((side * away).sum(axis=1) >= 0, 1.0, -1.0)[:, None]
        cands = yield_candidates(desired, back_dir, away, side)
    else:
        cands = np.asarray(candidates_m_s, float)
    if max_speed_m_s is not None:  # checked at the speed each is flown at, the desired one too
        speed = np.hypot(cands[:, 0], cands[:, 1])
        cands = cands * np.minimum(1.0, max_speed_m_s / np.maximum(speed, 1e-9))[:, None]
    vel = np.broadcast_to(cands[:, None, :], (cands.shape[0], points.shape[0], 2))
    sep = predicted_separation_m(points, vel, person_xy_m, person_vel_m_s, person_radius_m, config.horizon_s)
    now = np.hypot(*(points[:, None, :] - np.asarray(person_xy_m, float)[None]).transpose(2, 0, 1))
    now = now - np.asarray(person_radius_m, float)[None]  # (E, P)
    required = required_separation_m(now, config)[None]  # (1, E, P)
    margin = (sep - required).min(axis=(1, 2))  # (K,)
    safe = margin >= 0.0
    if safe[0]:
        return desired.copy(), False
    if static_gap_m is not None and drone_vel_m_s is not None:
        return _static_trajectory_choice(
            points, desired, cands, margin, static_gap_m, drone_vel_m_s, config, accel_m_s2
        )
    if static_dist_m is not None and np.asarray(static_dist_m).size:
        d = np.asarray(static_dist_m, float).reshape(-1)
        ahead = d[None, :] + (cands @ np.asarray(static_normal, float).reshape(-1, 2).T) * STATIC_HORIZON_S
        blocked = (ahead < np.minimum(STATIC_CLEARANCE_M, d)[None, :] - 1e-6).any(axis=1)
        blocked[0] = False
        if not (safe & ~blocked).any():  # caught between a walker and a static obstacle: closer to the latter
            blocked = (ahead < np.minimum(STATIC_CLEARANCE_MIN_M, d)[None, :] - 1e-6).any(axis=1)
            blocked[0] = False
        safe &= ~blocked
        margin = np.where(blocked, -np.inf, margin)
    if safe.any():
        cost = np.hypot(cands[:, 0] - desired[0], cands[:, 1] - desired[1])
        k = int(np.argmin(np.where(safe, cost, np.inf)))
    else:
        k = int(np.argmax(margin))
    return cands[k].copy(), True


def stopping_trajectories_m(
    xy_m: np.ndarray,
    vel_m_s: np.ndarray,
    candidates_m_s: np.ndarray,
    accel_m_s2: float,
    hold_s: float,
    samples: int = 9,
) -> np.ndarray:
    """Where a drone goes when it switches to each candidate velocity and then has to stop.

    The velocity changes from ``vel_m_s`` to the candidate at ``accel_m_s2`` (a straight line in velocity),
    is held for ``hold_s``, then the drone brakes to rest at ``accel_m_s2``; each trajectory is sampled at
    ``samples`` evenly spaced times from now to rest.

    Args:
        xy_m: (2,) the drone's position; vel_m_s: (2,) its velocity.
        candidates_m_s: (K, 2) candidate velocities.
        accel_m_s2: acceleration and deceleration.
        hold_s: how long each candidate is held.
        samples: S.

    Returns:
        (K, S, 2) positions.
    """
    x = np.asarray(xy_m, float)[:2]
    v0 = np.asarray(vel_m_s, float)[:2]
    vc = np.asarray(candidates_m_s, float).reshape(-1, 2)
    dv = vc - v0
    ndv = np.hypot(dv[:, 0], dv[:, 1])
    tau = ndv / accel_m_s2  # (K,) time to reach the candidate
    acc = dv / np.maximum(ndv, 1e-9)[:, None] * accel_m_s2
    speed = np.hypot(vc[:, 0], vc[:, 1])
    t_brake = speed / accel_m_s2
    dec = vc / np.maximum(speed, 1e-9)[:, None] * accel_m_s2
    t = np.linspace(0.0, 1.0, samples)[None, :] * (tau + hold_s + t_brake)[:, None]  # (K, S)
    t1 = np.minimum(t, tau[:, None])[..., None]
    ramp = v0 * t1 + 0.5 * acc[:, None, :] * t1**2
    t2 = np.clip(t - tau[:, None], 0.0, hold_s)[..., None]
    t3 = np.clip(t - tau[:, None] - hold_s, 0.0, t_brake[:, None])[..., None]
    brake = vc[:, None, :] * t3 - 0.5 * dec[:, None, :] * t3**2
    return x + ramp + vc[:, None, :] * t2 + brake


def _static_trajectory_choice(
    xy_m: np.ndarray,
    desired_m_s: np.ndarray,
    cands: np.ndarray,
    walker_margin_m: np.ndarray,
    static_gap_m: Callable[[np.ndarray], np.ndarray],
    drone_vel_m_s: np.ndarray,
    config: PeopleConfig,
    accel_m_s2: float,
) -> tuple[np.ndarray, bool]:
    """The yield among ``cands`` (K, 2) whose stopping trajectories keep clear of the static obstacles.

    See :func:`choose_safe_velocity` (``static_gap_m``): the trajectories start from each of the (E, 2)
    points ``xy_m`` (the drone, its reference, its braking point) with the drone's velocity, and each must
    keep the clearance (or the point's present gap, if smaller). ``walker_margin_m``: (K,) predicted
    separation excess from the walkers (>= 0: safe).
    """
    points = np.asarray(xy_m, float).reshape(-1, 2)
    hold = STATIC_HORIZON_S
    traj = np.stack(
        [stopping_trajectories_m(p, drone_vel_m_s, cands, accel_m_s2, hold) for p in points]
    )  # (E, K, S, 2)
    gap = np.asarray(static_gap_m(traj.reshape(-1, 2)), float).reshape(traj.shape[:3]).min(axis=2)  # (E, K)
    now = np.asarray(static_gap_m(points), float).reshape(-1, 1)  # (E, 1)
    safe = walker_margin_m >= 0.0
    cost = np.hypot(cands[:, 0] - desired_m_s[0], cands[:, 1] - desired_m_s[1])
    for clearance in (STATIC_CLEARANCE_M, STATIC_CLEARANCE_MIN_M):
        ok = safe & (gap >= np.minimum(clearance, now) - 1e-6).all(axis=0)
        if ok.any():
            k = int(np.argmin(np.where(ok, cost, np.inf)))
            return cands[k].copy(), True
    least_bad = np.minimum(walker_margin_m, (gap - np.minimum(STATIC_CLEARANCE_MIN_M, now)).min(axis=0))
    return cands[int(np.argmax(least_bad))].copy(), True


def class_caps_m_s(
    dist_m: np.ndarray,
    limit_m_s: np.ndarray,
    radius_m: np.ndarray,
    braking_m_s2: float,
    reaction_s: float = 0.0,
) -> np.ndarray:
    """(D, O) speed each class's limit allows at (D, O) surface distances: ``limit`` within its (O,)
    ``radius_m``, beyond it the speed ``v`` from which a drone that goes on for ``reaction_s`` and then brakes
    at ``braking_m_s2`` is down to ``limit`` at the radius, ``(v - limit) T + (v^2 - limit^2) / 2a = d - radius``:
    ``v = sqrt((limit + a T)^2 + 2 a (d - radius)) - a T`` (``sqrt(limit^2 + 2 a (d - radius))`` for T = 0);
    inf where the (O,) ``limit_m_s`` is."""
    lim = np.asarray(limit_m_s, float).reshape(1, -1)
    beyond = np.maximum(np.asarray(dist_m, float) - np.asarray(radius_m, float).reshape(1, -1), 0.0)
    finite = np.isfinite(lim)
    lead = braking_m_s2 * float(reaction_s)
    cap = np.sqrt((np.where(finite, lim, 0.0) + lead) ** 2 + 2.0 * braking_m_s2 * beyond) - lead
    return np.where(finite, cap, np.inf)


def speed_cap_m_s(
    dist_m: np.ndarray, limit_m_s: np.ndarray, radius_m: np.ndarray, braking_m_s2: float
) -> np.ndarray:
    """Speed allowed to each drone by the per-class limits near obstacles.

    Args:
        dist_m: (D, O) surface distance of each drone to each obstacle.
        limit_m_s: (O,) speed limit near each obstacle (inf: none).
        radius_m: (O,) influence radius of each limit.
        braking_m_s2: deceleration; outside the radius the cap is ``sqrt(limit^2 + 2 a (d - radius))``.

    Returns:
        (D,) allowed speed (inf where no limit applies).
    """
    d = np.asarray(dist_m, float)
    if d.ndim != 2 or d.shape[1] == 0:
        return np.full(d.shape[0] if d.ndim else 1, np.inf)
    cap = class_caps_m_s(d, limit_m_s, radius_m, braking_m_s2)
    return cap.min(axis=1)


def limit_approach_speed(
    velocity_m_s: np.ndarray,
    dist_m: np.ndarray,
    normal: np.ndarray,
    limit_m_s: np.ndarray,
    radius_m: np.ndarray,
    braking_m_s2: float,
    passes: int = 3,
    guarded: np.ndarray | None = None,
    reaction_s: float = 0.0,
    carried_m_s: np.ndarray | None = None,
) -> np.ndarray:
    """Velocities whose component towards each obstacle stays within the class's limit (speed and separation).

    The per-class limit bounds the drone's *approach* speed, ``-v . n`` with ``n`` the obstacle's outward
    normal at the drone: within the influence radius at most ``limit``, outside it at most the ramp of
    :func:`class_caps_m_s` (with ``reaction_s``). Motion along the obstacle's surface and
    away from it is not limited. An excess is removed along ``n`` only (``passes`` sweeps over the obstacles),
    unless that would raise the drone's approach speed towards a ``guarded`` obstacle within its influence
    radius (a drone passing between a person and a pole would be pushed onto the pole): that drone's velocity
    is then scaled down as a whole, keeping its direction, until every approach speed is within its cap.

    Args:
        velocity_m_s: (D, 2) velocities.
        dist_m: (D, O) surface distances; normal: (D, O, 2) outward unit normals at the drones.
        limit_m_s: (O,) approach limit of each obstacle (inf: none); radius_m: (O,) influence radii.
        braking_m_s2: deceleration of the ramp outside the radius.
        reaction_s: how long the drone goes on at its speed before it brakes (the ramp starts that much
            earlier; 0: the plain braking ramp).
        carried_m_s: (D, 2) velocity each drone flies on top of its command (a reference that ran ahead of
            the drone); its approach speed, where positive, is taken off each cap, down to 0 (None:
            nothing carried).
        guarded: (O,) bool, the obstacles a removal must not push a drone towards (None: all); the
            controller guards the standing ones (walkers are watched by the yield check).

    Returns:
        (D, 2) limited velocities (a new array).
    """
    v = np.asarray(velocity_m_s, float)[:, :2].copy()
    d = np.asarray(dist_m, float)
    if d.ndim != 2 or d.shape[1] == 0:
        return v
    lim = np.asarray(limit_m_s, float).reshape(1, -1)
    cap = class_caps_m_s(d, limit_m_s, radius_m, braking_m_s2, reaction_s)
    n = np.asarray(normal, float)[..., :2]
    if carried_m_s is not None:
        carried = approach_speed_m_s(np.asarray(carried_m_s, float)[:, None, :2], n)
        cap = np.maximum(cap - np.maximum(carried, 0.0), 0.0)
    before = approach_speed_m_s(v[:, None, :], n)  # (D, O) approach speeds
    original = v.copy()
    for _ in range(passes):
        for k in np.flatnonzero(np.isfinite(lim[0])):
            v = limit_approach(v, n[:, k], cap[:, k])
    after = approach_speed_m_s(v[:, None, :], n)
    near = d <= np.asarray(radius_m, float).reshape(1, -1)
    if guarded is not None:
        near = near & np.asarray(guarded, bool).reshape(1, -1)
    pushed = ((after > np.maximum(before, 0.0) + 1e-9) & near).any(axis=1)
    if pushed.any():
        v[pushed] = original[pushed] * scale_within(before[pushed], cap[pushed])[:, None]
    return v


def clamp_steps(
    targets_m: np.ndarray, positions_m: np.ndarray, cap_m_s: np.ndarray, lead_s: float
) -> np.ndarray:
    """(D, 2) targets no farther than ``cap * lead_s`` from each (D, 2) position (the speed the target asks)."""
    x = np.asarray(positions_m, float)[:, :2]
    step = np.asarray(targets_m, float)[:, :2] - x
    return x + limit_speed(step, np.asarray(cap_m_s, float).reshape(-1) * lead_s)
