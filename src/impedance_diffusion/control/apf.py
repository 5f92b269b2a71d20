"""Local APF tracking of the global path by the leader (the paper's section "Local APF Tracking").

At every control step the next waypoint of the global path is the temporary goal. The leader's command is the
total artificial force

* attraction ``F_att = k_att (w - x)``: magnitude ``k_att d_g`` towards the waypoint ``w`` (``d_g`` its
  distance);
* repulsion, per obstacle, ``F_rep = k_rep (1/d_obs - 1/d_safe) / d_obs^2`` along the direction away from the
  obstacle when ``d_obs <= d_safe``, else 0. ``d_obs`` is measured to the nearest point of the obstacle's
  footprint (see :mod:`~impedance_diffusion.world.obstacle_field`); the paper's point obstacles are the case
  of a zero-size footprint. Repulsions of all obstacles within ``d_safe`` add up.

Cruise speed: a waypoint inside the path tolerance is close by, so ``k_att d_g`` alone flies at about ``k_att``
times the tolerance (0.45-0.75 m/s for Table I), half the paper's observed 1.0-1.2 m/s. While the temporary goal
is not the final one, the attraction's magnitude is therefore floored at ``cruise_speed_m_s`` (its direction is
the law's); towards the final goal the plain law decelerates the leader onto it, or by default
(the drone's ``braking_m_s2``) the floor follows a braking profile ``min(cruise, sqrt(2 a d), k_stop d)`` of the
distance ``d`` to the goal, so the leader keeps its cruise speed until it must brake.

Near standing obstacles other than people the command passes a braking-distance check (the drone's ``braking_m_s2``,
:mod:`~impedance_diffusion.control.braking`): its approach speed towards each one, and the drone's own
momentum, must let the drone stop short of the surface.

The force is read as a velocity command (unit mobility: ``k_att`` in 1/s, ``k_rep`` in m^4/s), limited in
speed and in acceleration, and turned into the leader's position setpoint: the setpoint is a kinematic
reference point ``r`` that the APF moves, ``r <- r + v(r) dt`` - the literal "setpoint = position + velocity
command * dt" with the setpoint as the position - and the Crazyflie tracks ``r``. The reference is kept within
``max_reference_lead_m`` of the measured leader so it can never run away from the drone. A drone tracking ``r``
lags it by ``2 zeta / w_n * v`` (about 0.5 m at 1.1 m/s), so by default (``feedforward_lag``) the setpoint sent
is ``r + v * tracking_lag_s`` (:class:`~impedance_diffusion.control.drone.DroneModel`, 0.45 s): the drone flies
where the APF was evaluated, at the commanded speed, instead of cutting bends behind it and accelerating slowly
from rest. Where a person is within its class's speed-limit radius the feed-forward fades out, so the people
layer's limits act on the lagging drone they were set for. (Evaluating the APF at the measured position instead
closes its loop through the drone's tracking lag, and near an obstacle the leader oscillates: measured and not
kept, see ``docs/benchmarks.md``.)

A goal closer than ``d_safe`` to an obstacle cannot be reached under the plain law: the repulsion balances the
attraction short of it (the classic goal-non-reachable-with-obstacles-nearby problem). While the temporary
goal is the final one, each obstacle's safety radius is therefore capped at the goal's own distance to that
obstacle, ``d_safe_i = min(d_safe, d(goal, obstacle_i))`` (``cap_safety_radius_at_goal``): the goal becomes an
equilibrium and the leader may come as close to an obstacle as the goal itself is.

The same problem stops the leader in any passage narrower than ``2 d_safe`` that the global plan goes
through (a gate, a gap between a pole and a person): repulsion from both sides balances the attraction at the
entrance. The global plan was made for this scene, so the leader trusts it: each static obstacle's safety
radius is capped at :data:`PATH_CAP_FACTOR` times the plan's own clearance from that obstacle along the stretch of
path around the current waypoint (``cap_safety_radius_at_path``). Repulsion still acts in full when the leader
strays closer to an obstacle than its plan, and always for moving obstacles, which the plan cannot know.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from impedance_diffusion.control.approach import limit_speed
from impedance_diffusion.control.braking import limit_stopping_velocity
from impedance_diffusion.control.drone import DroneModel
from impedance_diffusion.errors import field_error
from impedance_diffusion.validation import (
    check_bool,
    check_fields,
    check_positive,
)
from impedance_diffusion.world.polyline import as_polyline, resample_by_spacing

#: Share of the global path's clearance from a standing obstacle at which its repulsion starts (< 1: slack).
PATH_CAP_FACTOR = 0.9
#: Path length ahead of (and behind) the current waypoint that the path cap considers (m).
PATH_CAP_LOOKAHEAD_M = 0.6
#: The capped safety radius never falls below this (drone radius plus margin), so a plan that grazes an
#: obstacle is still corrected (m).
PATH_CAP_MIN_M = 0.15
#: Slope of the goal braking profile's last centimetres (keeps it Lipschitz at the goal), 1/s.
GOAL_STOP_GAIN_PER_S = 6.0
#: The lag feed-forward fades in and out over this time (no setpoint jumps), s.
FEEDFORWARD_RAMP_S = 0.4
#: Surface distance of the drone's centre that the braking-distance check near standing obstacles leaves (m).
STOPPING_MARGIN_M = 0.10


#: Floor on ``d_obs`` so the repulsion stays finite at (or inside) a surface (m).
MIN_DISTANCE_M = 0.02
#: The global path is resampled to waypoints this far apart (m).
WAYPOINT_SPACING_M = 0.10
#: Distance beyond a soft class's speed-limit radius at which the lag feed-forward starts to fade out (m).
FEEDFORWARD_SOFT_MARGIN_M = 0.3


@dataclass(frozen=True)
class APFConfig:
    """Gains and limits of the leader's APF tracker (the rate limit on the command is the drone's
    ``DroneModel.max_accel_m_s2``; the repulsion floor and waypoint spacing are module constants).

    Attributes:
        attraction_gain_per_s: ``k_att``, 1/s (paper and authors' code: 1.5); default 1.5.
        repulsion_gain_m4_per_s: ``k_rep``, m^4/s; default 1.5.
        safety_radius_m: ``d_safe``, repulsion acts within this surface distance, m; default 0.45.
        max_speed_m_s: limit on the commanded speed, m/s; default 1.5.
        goal_tolerance_m: the goal counts as reached within this distance, m; default 0.10.
        max_reference_lead_m: largest distance of the reference from the measured leader, m; default 0.50.
        cap_safety_radius_at_goal: cap each obstacle's ``d_safe`` at the goal's distance to it while the final
            goal is the temporary goal (see the module docstring); default True.
        cap_safety_radius_at_path: cap each static obstacle's ``d_safe`` at :data:`PATH_CAP_FACTOR` times the
            global path's own clearance from it near the current waypoint (see the module docstring); default
            True.
        cruise_speed_m_s: floor on the attraction's magnitude while the temporary goal is not the final one,
            m/s (None: the plain law everywhere); see the module docstring; default 1.1.
        feedforward_lag: the setpoint sent is the reference plus the velocity command times the drone's
            tracking lag, which cancels it (see the module docstring; False: the reference itself, the paper);
            default True. The setpoint then moves at most at the step's speed limit, so a backend that tracks
            faster than the simulator's drone is not driven above it.
    """

    attraction_gain_per_s: float = 1.5
    repulsion_gain_m4_per_s: float = 1.5
    safety_radius_m: float = 0.45
    max_speed_m_s: float = 1.5
    goal_tolerance_m: float = 0.10
    max_reference_lead_m: float = 0.50
    cap_safety_radius_at_goal: bool = True
    cap_safety_radius_at_path: bool = True
    cruise_speed_m_s: float | None = 1.1
    feedforward_lag: bool = True

    def __post_init__(self) -> None:
        positive = (
            "attraction_gain_per_s",
            "repulsion_gain_m4_per_s",
            "safety_radius_m",
            "max_speed_m_s",
            "goal_tolerance_m",
            "max_reference_lead_m",
        )
        check_fields(self, check_positive, positive)
        check_fields(
            self, check_bool, ("cap_safety_radius_at_goal", "cap_safety_radius_at_path", "feedforward_lag")
        )
        if self.cruise_speed_m_s is not None:  # the speed limit still applies after it
            check_fields(self, check_positive, ("cruise_speed_m_s",))
        if self.safety_radius_m <= MIN_DISTANCE_M:
            raise field_error(
                "APFConfig", "safety_radius_m", self.safety_radius_m, f"must be > {MIN_DISTANCE_M} m"
            )


def attractive_force(position_m: np.ndarray, waypoint_m: np.ndarray, gain_per_s: float) -> np.ndarray:
    """``k_att (w - x)``: (2,) pull towards the waypoint with magnitude ``k_att * d_g``."""
    return gain_per_s * (np.asarray(waypoint_m, float)[:2] - np.asarray(position_m, float)[:2])


def repulsive_force(
    dist_m: np.ndarray,
    normal: np.ndarray,
    gain_m4_per_s: float,
    safety_radius_m: float | np.ndarray,
    min_distance_m: float = 0.02,
) -> np.ndarray:
    """Sum over obstacles of ``k_rep (1/d - 1/d_safe) / d^2`` along each away-from-obstacle normal.

    Args:
        dist_m: (O,) surface distances ``d_obs`` from the drone to each obstacle.
        normal: (O, 2) unit vectors pointing away from each obstacle.
        gain_m4_per_s: ``k_rep``.
        safety_radius_m: ``d_safe``, scalar or (O,) per obstacle; obstacles farther than it contribute
            nothing.
        min_distance_m: ``d_obs`` is floored at this value (a drone at or inside a surface gets the largest
            push).

    Returns:
        (2,) total repulsion.
    """
    d = np.asarray(dist_m, float).reshape(-1)
    radius = np.broadcast_to(np.asarray(safety_radius_m, float), d.shape)
    active = d <= radius
    if not active.any():
        return np.zeros(2)
    da = np.maximum(d[active], min_distance_m)
    magnitude = gain_m4_per_s * np.maximum(1.0 / da - 1.0 / radius[active], 0.0) / da**2
    return (magnitude[:, None] * np.asarray(normal, float).reshape(-1, 2)[active]).sum(axis=0)


def limit_velocity(
    desired_m_s: np.ndarray,
    previous_m_s: np.ndarray,
    max_speed_m_s: float,
    max_accel_m_s2: float,
    dt_s: float,
) -> np.ndarray:
    """Clip a (2,) velocity command to ``max_speed_m_s`` and its change to ``max_accel_m_s2 * dt_s``."""
    v = limit_speed(desired_m_s, max_speed_m_s)
    dv = v - previous_m_s
    step = float(np.hypot(dv[0], dv[1]))
    max_step = max_accel_m_s2 * dt_s
    if step > max_step:
        v = previous_m_s + dv * (max_step / step)
    return v


class WaypointTracker:
    """The leader's temporary goal on the global path.

    The path is resampled every ``spacing_m`` (start and goal kept). The current waypoint advances, never goes
    back, and skips every waypoint already within the tolerance of the leader, so the temporary goal is the
    first waypoint farther than the tolerance (the final waypoint, the goal, is never skipped).

    Args:
        path_m: (M, 2) global path, M >= 1.
        spacing_m: resampling spacing.
    """

    def __init__(self, path_m: np.ndarray, spacing_m: float) -> None:
        path = as_polyline(path_m, "path_m", min_points=1)
        self.waypoints_m = resample_by_spacing(path, spacing_m) if path.shape[0] > 1 else path.copy()
        self.index = 0

    @property
    def goal_m(self) -> np.ndarray:
        return self.waypoints_m[-1]

    @property
    def at_final(self) -> bool:
        return self.index == len(self.waypoints_m) - 1

    def reset(self) -> None:
        self.index = 0

    def update(self, position_m: np.ndarray, tolerance_m: float) -> np.ndarray:
        """Skip waypoints within ``tolerance_m`` of (2,) ``position_m``; return the current (2,) waypoint."""
        p = np.asarray(position_m, float)[:2]
        last = len(self.waypoints_m) - 1
        while self.index < last:
            w = self.waypoints_m[self.index]
            if np.hypot(w[0] - p[0], w[1] - p[1]) > tolerance_m:
                break
            self.index += 1
        return self.waypoints_m[self.index]


def apf_velocity(
    position_m: np.ndarray,
    waypoint_m: np.ndarray,
    dist_m: np.ndarray,
    normal: np.ndarray,
    config: APFConfig,
    safety_radius_m: float | np.ndarray | None = None,
    at_final: bool = True,
    goal_m: np.ndarray | None = None,
    braking_m_s2: float | None = None,
) -> np.ndarray:
    """Unlimited (2,) velocity command ``F_att + F_rep`` at ``position_m``.

    ``safety_radius_m`` overrides ``config.safety_radius_m`` (scalar or (O,) per obstacle). Unless
    ``at_final`` (the waypoint is the final goal), the attraction is floored at ``config.cruise_speed_m_s``;
    with ``braking_m_s2`` (the drone's deceleration) and ``goal_m`` (2,) the floor follows the braking profile
    :func:`goal_braking_speed_m_s` of the distance to the goal, at the final goal too, instead of the plain
    law's exponential approach.
    """
    radius = config.safety_radius_m if safety_radius_m is None else safety_radius_m
    rep = repulsive_force(dist_m, normal, config.repulsion_gain_m4_per_s, radius, MIN_DISTANCE_M)
    att = attractive_force(position_m, waypoint_m, config.attraction_gain_per_s)
    cruise = config.cruise_speed_m_s
    if cruise is not None and braking_m_s2 is not None and goal_m is not None:
        g = np.asarray(goal_m, float)[:2] - np.asarray(position_m, float)[:2]
        floor = goal_braking_speed_m_s(float(np.hypot(g[0], g[1])), cruise, config, braking_m_s2)
        att = cruise_attraction(att, floor)
    elif not at_final and cruise is not None:
        att = cruise_attraction(att, cruise)
    return att + rep


def goal_braking_speed_m_s(
    goal_distance_m: float, cruise_speed_m_s: float, config: APFConfig, braking_m_s2: float
) -> float:
    """Speed from which the leader stops at the goal ``goal_distance_m`` ahead at ``braking_m_s2``.

    ``min(cruise, sqrt(2 a d), GOAL_STOP_GAIN_PER_S d)`` (m/s).
    """
    a = float(braking_m_s2)
    d = max(goal_distance_m, 0.0)
    return float(min(cruise_speed_m_s, np.sqrt(2.0 * a * d), GOAL_STOP_GAIN_PER_S * d))


def compensates_lag(
    dist_m: np.ndarray, soft: np.ndarray, speed_limit_radius_m: np.ndarray, config: APFConfig
) -> bool:
    """Whether the leader flies the feed-forward and the goal braking profile this step.

    Args:
        dist_m: (O,) surface distances of the APF point from every obstacle.
        soft: (O,) bool, the obstacle's class is soft (a person).
        speed_limit_radius_m: (O,) radius of each obstacle's class speed limit (0: none).
        config: APF settings.

    Returns:
        False where a soft obstacle lies within its radius plus ``feedforward_soft_margin_m`` (there the
        reference is tracked with the drone's lag, as the people layer's limits assume); True otherwise.
    """
    reach = np.asarray(speed_limit_radius_m, float) + FEEDFORWARD_SOFT_MARGIN_M
    return not bool((np.asarray(soft, bool) & (np.asarray(dist_m, float) < reach)).any())


def cruise_attraction(attraction_m_s: np.ndarray, cruise_speed_m_s: float) -> np.ndarray:
    """(2,) attraction with its magnitude floored at ``cruise_speed_m_s`` (direction kept; zero stays zero)."""
    a = np.asarray(attraction_m_s, float)
    norm = float(np.hypot(a[0], a[1]))
    if norm <= 1e-9 or norm >= cruise_speed_m_s:
        return a
    return a * (cruise_speed_m_s / norm)


def path_safety_radius_m(
    waypoint_clearance_m: np.ndarray, index: int, spacing_m: float, config: APFConfig
) -> np.ndarray:
    """(O,) per-obstacle ``d_safe`` capped at the plan's clearance near waypoint ``index``.

    Args:
        waypoint_clearance_m: (M, O) distance from every waypoint to every obstacle (inf: never capped).
        index: current waypoint.
        spacing_m: waypoint spacing.
        config: APF settings.
    """
    reach = max(1, int(np.ceil(PATH_CAP_LOOKAHEAD_M / spacing_m)))
    window = waypoint_clearance_m[max(0, index - reach) : index + reach + 1]
    cap = PATH_CAP_FACTOR * window.min(axis=0)
    return np.clip(cap, max(MIN_DISTANCE_M, PATH_CAP_MIN_M), config.safety_radius_m)


def goal_safety_radius_m(goal_dist_m: np.ndarray, config: APFConfig) -> np.ndarray:
    """(O,) ``min(d_safe, d(goal, obstacle_i))``, floored at ``min_distance_m``."""
    return np.clip(np.asarray(goal_dist_m, float), MIN_DISTANCE_M, config.safety_radius_m)


class LeaderCommand:
    """The leader's velocity command and position setpoint, step by step (see the module docstring).

    Args:
        config: APF settings.
        dt_s: control period.
        drone: the drone's tracking lag and braking deceleration.
    """

    def __init__(self, config: APFConfig, dt_s: float, drone: DroneModel | None = None) -> None:
        self.config = config
        self.dt_s = dt_s
        self.drone = drone or DroneModel()
        self.velocity_m_s = np.zeros(2)
        self.reference_m = np.zeros(2)
        self.feedforward_share = 1.0
        self._setpoint_m: np.ndarray | None = None

    def reset(self, leader_xy_m: np.ndarray) -> None:
        self.velocity_m_s = np.zeros(2)
        self.feedforward_share = 1.0
        self._setpoint_m = None
        self.reference_m = np.asarray(leader_xy_m, float)[:2].copy()

    def feedforward_lead_s(self) -> float:
        """How far ahead of the reference, in seconds of the velocity command, the last setpoint was put (the
        tracking lag times the feed-forward's share; 0 without the feed-forward)."""
        return (self.drone.tracking_lag_s if self.config.feedforward_lag else 0.0) * self.feedforward_share

    def apf_point(self) -> np.ndarray:
        """(2,) the point where the APF is evaluated: the reference."""
        return self.reference_m.copy()

    def limited(self, desired_m_s: np.ndarray, max_speed_m_s: float | None = None) -> np.ndarray:
        """(2,) ``desired_m_s`` limited in speed (``max_speed_m_s`` or the config's) and in acceleration."""
        cfg = self.config
        top = cfg.max_speed_m_s if max_speed_m_s is None else min(cfg.max_speed_m_s, max_speed_m_s)
        return limit_velocity(desired_m_s, self.velocity_m_s, top, self.drone.max_accel_m_s2, self.dt_s)

    def _stopping_checked(
        self,
        velocity_m_s: np.ndarray,
        still_dist_m: np.ndarray | None,
        still_normal: np.ndarray | None,
        drone_velocity_m_s: np.ndarray | None,
    ) -> np.ndarray:
        """(2,) the command after the braking-distance check (unchanged without the geometry)."""
        if still_dist_m is None or still_normal is None:
            return velocity_m_s
        return limit_stopping_velocity(
            velocity_m_s,
            still_dist_m,
            still_normal,
            self.drone.braking_m_s2,
            STOPPING_MARGIN_M,
            drone_velocity_m_s,
            self.drone.tracking_lag_s,
        )

    def update(
        self,
        leader_xy_m: np.ndarray,
        desired_m_s: np.ndarray,
        max_speed_m_s: float | None = None,
        yielding: bool = False,
        compensate_lag: bool = True,
        still_dist_m: np.ndarray | None = None,
        still_normal: np.ndarray | None = None,
        drone_velocity_m_s: np.ndarray | None = None,
    ) -> np.ndarray:
        """Limit ``desired_m_s`` (2,), advance the setpoint and return it (2,).

        ``max_speed_m_s`` lowers the speed limit for this step, and the reference's
        lead over the measured leader to ``max_speed_m_s * tracking_lag_s`` (the tracking lag at that speed),
        so the drone itself slows down, not only its reference. ``yielding``: the command is a yield to a
        person (``control.people``): it is taken as it is, without the acceleration limit, and the setpoint is
        pulled back to the measured leader (``x + v * tracking_lag_s``), so the drone cannot go on towards a
        reference that ran ahead into the person's path. ``compensate_lag``: the share of
        the lag feed-forward applied moves towards 1 (True) or 0 (False) by ``dt /`` :data:`FEEDFORWARD_RAMP_S`
        per step. ``still_dist_m`` (O,) and ``still_normal`` (O, 2): the measured leader's surface distances and
        outward normals of the standing obstacles; the limited command passes the
        braking-distance check (:func:`~impedance_diffusion.control.braking.limit_stopping_velocity`), also
        against the momentum of ``drone_velocity_m_s`` (2,), the drone's measured velocity.
        """
        cfg = self.config
        x = np.asarray(leader_xy_m, float)[:2]
        if yielding:
            self._setpoint_m = None
            top = cfg.max_speed_m_s if max_speed_m_s is None else min(cfg.max_speed_m_s, max_speed_m_s)
            v = limit_speed(desired_m_s, top)
            self.velocity_m_s = self._stopping_checked(v, still_dist_m, still_normal, drone_velocity_m_s)
            self.reference_m = x + v * self.drone.tracking_lag_s
            return self.reference_m.copy()
        v = self.limited(desired_m_s, max_speed_m_s)
        self.velocity_m_s = self._stopping_checked(v, still_dist_m, still_normal, drone_velocity_m_s)
        r = self.reference_m + self.velocity_m_s * self.dt_s
        gap = r - x
        dist = float(np.hypot(gap[0], gap[1]))
        lead = cfg.max_reference_lead_m
        if max_speed_m_s is not None:  # a drone tracking a reference this far ahead flies about this fast
            lead = min(lead, max_speed_m_s * self.drone.tracking_lag_s)
        if dist > lead:
            r = x + gap * (lead / dist)
        self.reference_m = r
        step = self.dt_s / FEEDFORWARD_RAMP_S
        target = 1.0 if compensate_lag else 0.0
        self.feedforward_share = float(
            np.clip(target, self.feedforward_share - step, self.feedforward_share + step)
        )
        ff = (self.drone.tracking_lag_s if cfg.feedforward_lag else 0.0) * self.feedforward_share
        if ff <= 0.0:
            self._setpoint_m = r.copy()
            return r.copy()
        sp = r + self.velocity_m_s * ff  # cancels the drone's tracking lag
        top = cfg.max_speed_m_s if max_speed_m_s is None else min(cfg.max_speed_m_s, max_speed_m_s)
        if self._setpoint_m is not None:  # the setpoint itself moves no faster than the speed limit
            step = sp - self._setpoint_m
            size = float(np.hypot(step[0], step[1]))
            if size > top * self.dt_s:
                sp = self._setpoint_m + step * (top * self.dt_s / size)
        gap = sp - x
        dist = float(np.hypot(gap[0], gap[1]))
        if dist > lead:
            sp = x + gap * (lead / dist)
        self._setpoint_m = sp.copy()
        return sp
