"""The swarm controller: APF leader tracking, formation impedance and drone--obstacle impedance per step.

One :meth:`SwarmController.step` turns measured poses and obstacle positions into position setpoints:

1. the *active class* is the class of the obstacle nearest to the leader (surface distance); it selects the
   waypoint tolerance and the formation radius ``R`` (its separation distance);
2. the leader flies the APF command towards its current waypoint (:mod:`~impedance_diffusion.control.apf`);
3. each follower's formation link uses the hard set (the active class's drone--drone link, or ``hard_class``'s
   when the active class is soft) or, while its hysteresis flag is on, the link of the nearest soft obstacle's
   class (:mod:`~impedance_diffusion.control.hysteresis`);
4. follower targets ``x_L + beta z + r_j`` (:mod:`~impedance_diffusion.control.formation`) are pushed by the
   drone--obstacle impedance (:mod:`~impedance_diffusion.control.obstacle_impedance`);
5. safety projections beyond the paper, alternated ``safety_rounds`` times: drone separation
   (:func:`~impedance_diffusion.control.formation.enforce_separation`), then clearance from obstacles, from
   moving obstacles' look-ahead positions and from the arena walls
   (:func:`~impedance_diffusion.control.obstacle_impedance.keep_clear`), which has the last word; a follower
   whose target those projections keep from its slot for a while takes a grid path around the obstacle or the
   leader in its way (:mod:`~impedance_diffusion.control.escape`);
6. the people layer (:mod:`~impedance_diffusion.control.people`, ``ControllerConfig.people``): obstacles that
   move are tracked from the reported centres; the leader's APF command gets the TTC repulsion and the yield
   check, each follower's target the yield check; every drone is slowed within the speed-limit radius of a
   class that has one (the leader to the smallest cap of any drone of the swarm), and the obstacle clearance
   projection runs once more after it. The limits are read from each obstacle's parameters when they have
   ``max_speed_near_m_s`` and ``speed_limit_radius_m`` (Table I's entries do; other parameter sources may not).
   By default (``PeopleConfig.speed_limit_mode="approach"``) a limit bounds each drone's own approach speed
   towards the obstacle and its speed within the radius stays under the yield speed; ``"speed"`` caps the
   speed. Near the goal the formation turns so its slots keep clear of the walkers' tracked lanes
   (:mod:`~impedance_diffusion.control.lane_slots`).

With ``ObstacleImpedanceConfig()`` (``horizon_s=None``, ``min_clearance_m=0``) the drone--obstacle step is the
paper's literal equation with no projection; the default config uses a 0.3 s deflection horizon and a 0.15 m
clearance, the settings that fly the paper's 20 configurations without contact.

The parameters of every obstacle are looked up once, at construction, from a
``ParameterSource`` (:mod:`~impedance_diffusion.control.parameter_source`). The measured poses are the
backend's own :class:`~impedance_diffusion.swarm_state.SwarmState`, passed in unchanged.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from impedance_diffusion.control.apf import (
    APFConfig,
    LeaderCommand,
    WaypointTracker,
    apf_velocity,
    compensates_lag,
    goal_safety_radius_m,
    path_safety_radius_m,
)
from impedance_diffusion.control.escape import EscapeConfig, FollowerEscape
from impedance_diffusion.control.formation import (
    FormationConfig,
    FormationImpedance,
    SeparationFilter,
    enforce_separation,
    formation_offsets_m,
    min_formation_radius_m,
)
from impedance_diffusion.control.gap_acceptance import GapAcceptance
from impedance_diffusion.control.hysteresis import HysteresisConfig, HysteresisSwitch
from impedance_diffusion.control.lane_slots import LaneMemory, LaneSlots, candidate_slots_m, slot_margin_m
from impedance_diffusion.control.obstacle_impedance import (
    ObstacleImpedance,
    ObstacleImpedanceConfig,
    keep_clear,
)
from impedance_diffusion.control.parameter_source import LinkLike, ParametersLike, ParameterSource
from impedance_diffusion.control.people import (
    PeopleConfig,
    PeopleTracker,
    choose_safe_velocity,
    clamp_steps,
    limit_approach_speed,
    speed_cap_m_s,
    ttc_repulsion,
)
from impedance_diffusion.control.slot_assignment import (
    SlotAssignment,
    SlotAssignmentConfig,
    rest_deflection_m,
)
from impedance_diffusion.control.state import ControlOutput
from impedance_diffusion.swarm_state import SwarmState
from impedance_diffusion.validation import (
    check_fields,
    check_instance,
    check_int,
    check_range,
    check_str,
)
from impedance_diffusion.world.obstacle_field import ObstacleField
from impedance_diffusion.world.scenario import Arena

logger = logging.getLogger(__name__)

_WALL_NORMALS = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])

#: Highest control rate accepted (Hz); a flight's log holds max_time_s x rate steps.
MAX_CONTROL_RATE_HZ = 500.0
#: Deflection horizon of the default controller (see ``obstacle_impedance``); None would be the paper's dt.
DEFAULT_DEFLECTION_HORIZON_S = 0.30
#: Safety clearance of follower targets from obstacle surfaces in the default controller (m).
DEFAULT_MIN_CLEARANCE_M = 0.15


@dataclass(frozen=True)
class ControllerConfig:
    """Settings of the whole swarm controller.

    Attributes:
        control_rate_hz: control frequency (paper: 24 Hz).
        apf: leader tracking.
        formation: formation impedance.
        obstacle_impedance: drone--obstacle impedance; the default uses a deflection horizon of
            :data:`DEFAULT_DEFLECTION_HORIZON_S` (``ObstacleImpedanceConfig()`` is the paper's literal
            ``dt``).
        human_hysteresis: NearHuman thresholds.
        hard_class: class whose drone--drone link is the hard set while the active class is soft.
        default_class: class used for tolerance and separation when the scenario has no obstacle.
        safety_rounds: alternations of the drone-separation and obstacle-clearance projections of the
            follower targets (obstacle clearance last).
        escape: grid paths for followers whose way to the slot is blocked
            (:mod:`~impedance_diffusion.control.escape`; needs the arena).
        people: the layer for people who move and the per-class speed limits
            (:mod:`~impedance_diffusion.control.people`).
        slot_assignment: free slots at the goal assigned to the followers jointly once the leader is there
            (:mod:`~impedance_diffusion.control.slot_assignment`; needs the arena).
    """

    control_rate_hz: float = 24.0
    apf: APFConfig = field(default_factory=APFConfig)
    formation: FormationConfig = field(default_factory=FormationConfig)
    obstacle_impedance: ObstacleImpedanceConfig = field(
        default_factory=lambda: ObstacleImpedanceConfig(
            horizon_s=DEFAULT_DEFLECTION_HORIZON_S,
            min_clearance_m=DEFAULT_MIN_CLEARANCE_M,
            cap_at_penetration=True,
        )
    )
    human_hysteresis: HysteresisConfig = field(default_factory=HysteresisConfig)
    hard_class: str = "cylinder"
    default_class: str = "cylinder"
    safety_rounds: int = 2
    people: PeopleConfig = field(default_factory=PeopleConfig)
    escape: EscapeConfig = field(default_factory=EscapeConfig)
    slot_assignment: SlotAssignmentConfig = field(default_factory=SlotAssignmentConfig)

    def __post_init__(self) -> None:
        check_fields(self, check_range, ("control_rate_hz",), 0.0, MAX_CONTROL_RATE_HZ, low_open=True)
        check_fields(self, check_instance, ("apf",), APFConfig)
        check_fields(self, check_instance, ("formation",), FormationConfig)
        check_fields(self, check_instance, ("obstacle_impedance",), ObstacleImpedanceConfig)
        check_fields(self, check_instance, ("human_hysteresis",), HysteresisConfig)
        check_fields(self, check_instance, ("people",), PeopleConfig)
        check_fields(self, check_instance, ("escape",), EscapeConfig)
        check_fields(self, check_instance, ("slot_assignment",), SlotAssignmentConfig)
        check_fields(self, check_int, ("safety_rounds",), 1, 20)
        check_fields(self, check_str, ("hard_class", "default_class"))

    @property
    def dt_s(self) -> float:
        return 1.0 / self.control_rate_hz


def _limit(value: float | None) -> float:
    return float("inf") if value is None else float(value)


def _link_array(links: list[LinkLike]) -> np.ndarray:
    return np.array([[lk.mass_kg, lk.stiffness_n_per_m, lk.damping_ns_per_m] for lk in links], float).reshape(
        -1, 3
    )


def obstacle_parameters(parameters: ParameterSource, field_: ObstacleField) -> list[ParametersLike]:
    """Each obstacle's parameters, in the field's order (see :meth:`ParameterSource.for_obstacle`)."""
    return [parameters.for_obstacle(o.name, o.kind) for o in field_.obstacles]


class SwarmController:
    """Stateful controller of one leader and F followers.

    Args:
        field_: obstacle geometry.
        path_m: (M, 2) global path, start to goal.
        parameters: per-class impedance parameters.
        angles_rad: (F,) formation angles theta_j.
        altitude_m: flight altitude of every setpoint.
        config: settings.
        arena: when given, its walls are kept ``min_clearance_m`` away from follower targets like obstacles (so
            the geofence never has to clip two targets onto the same spot).
    """

    def __init__(
        self,
        field_: ObstacleField,
        path_m: np.ndarray,
        parameters: ParameterSource,
        angles_rad: np.ndarray,
        altitude_m: float,
        config: ControllerConfig | None = None,
        arena: Arena | None = None,
    ) -> None:
        self.config = config or ControllerConfig()
        self.arena = arena
        self.field = field_
        self.angles_rad = np.asarray(angles_rad, float).reshape(-1)
        self.num_followers = self.angles_rad.size
        self.altitude_m = float(altitude_m)
        self._set_path(path_m)
        per_obstacle = obstacle_parameters(parameters, field_)
        self._soft = np.array([bool(p.soft) for p in per_obstacle], dtype=bool)
        default = parameters.for_class(self.config.default_class)
        self._default = default
        self._tolerance = np.array([p.global_path_tolerance_m for p in per_obstacle], float)
        self._separation = np.array([p.separation_distance_m for p in per_obstacle], float)
        self._dd = _link_array([p.drone_drone for p in per_obstacle])  # (O, 3) m, k, d
        self._hard_fallback = _link_array([parameters.for_class(self.config.hard_class).drone_drone])[0]
        self._default_dd = _link_array([default.drone_drone])[0]
        do = _link_array([p.drone_obstacle for p in per_obstacle])
        self.obstacle_impedance = ObstacleImpedance(
            self.num_followers,
            np.array([p.obstacle_deflection_m for p in per_obstacle], float),
            do[:, 0],
            do[:, 1],
            do[:, 2],
            self.config.obstacle_impedance,
        )
        self.deflection_radius_m = self.obstacle_impedance.d_def.reshape(-1).copy()
        self.formation = FormationImpedance(self.num_followers, self.config.formation)
        self.hysteresis = HysteresisSwitch(self.num_followers, self.config.human_hysteresis)
        self.separation = SeparationFilter(
            default.separation_distance_m, self.config.formation.separation_rate_m_s
        )
        self._soft_idx = np.flatnonzero(self._soft)
        unit = formation_offsets_m(self.angles_rad, 1.0)[:, :2]
        self.min_radius_m = min_formation_radius_m(self.angles_rad, self.config.formation.min_slot_spacing_m)
        self._slot_gap = np.linalg.norm(
            unit[:, None, :] - unit[None, :, :], axis=2
        )  # (F, F) slot distance / R
        self.leader = LeaderCommand(self.config.apf, self.config.dt_s)
        self.escape = (
            FollowerEscape(self.num_followers, field_, arena, self.config.escape, self.config.dt_s)
            if arena is not None
            else None
        )
        self.slot_assignment = (
            SlotAssignment(field_, arena, self.config.slot_assignment, self.config.dt_s)
            if arena is not None
            else None
        )
        self._prev_leader: np.ndarray | None = None
        self._prev_t: float | None = None
        self._leader_vel = np.zeros(3)
        self._prev_centres: np.ndarray | None = None
        self._prev_centres_t: float | None = None
        self._obstacle_vel: np.ndarray | None = None
        self.people = PeopleTracker(field_.num_obstacles, self.config.people.velocity_smoothing)
        self._radius = np.array([o.bounding_radius_m() for o in field_.obstacles], float)
        self._speed_limit = np.array(
            [_limit(getattr(p, "max_speed_near_m_s", None)) for p in per_obstacle], float
        )
        self._speed_radius = np.array(
            [getattr(p, "speed_limit_radius_m", None) or 0.0 for p in per_obstacle], float
        )
        self.yielding = np.zeros(1 + self.num_followers, dtype=bool)
        self._walking = np.zeros(field_.num_obstacles, dtype=bool)
        self.lanes = LaneMemory(field_.num_obstacles)
        self.lane_slots = LaneSlots(self.angles_rad, self.config.people.lane_slots)
        self.gaps = GapAcceptance(
            field_.num_obstacles, 1 + self.num_followers, self.config.people.gap_acceptance
        )

    def _set_path(self, path_m: np.ndarray) -> None:
        self.tracker = WaypointTracker(path_m, self.config.apf.waypoint_spacing_m)
        field_ = self.field
        clearance = field_.query(self.tracker.waypoints_m)[0] if field_.num_obstacles else np.zeros((1, 0))
        moving = np.array([o.motion is not None for o in field_.obstacles], dtype=bool)
        self._waypoint_clearance = np.where(moving[None, :], np.inf, clearance)  # (M, O)

    def replace_path(self, path_m: np.ndarray) -> None:
        """Fly ``path_m`` ((M, 2) metres, from near the leader to the same goal) from the next step on.

        The formation, impedance and people state carry on; the leader tracks the new path's waypoints from
        its first.
        """
        self._set_path(path_m)

    @property
    def goal_m(self) -> np.ndarray:
        return self.tracker.goal_m

    def initial_separation_m(self, leader_xy_m: np.ndarray) -> float:
        """Formation radius of the class nearest to ``leader_xy_m`` (the radius used at the first step), at
        least :attr:`min_radius_m`."""
        dist, _ = self.field.query(np.asarray(leader_xy_m, float).reshape(1, 2))
        if dist.shape[1] == 0:
            return max(float(self._default.separation_distance_m), self.min_radius_m)
        return max(float(self._separation[int(np.argmin(dist[0]))]), self.min_radius_m)

    def reset(self, state: SwarmState) -> None:
        """Clear all state before a flight; the formation radius starts at the nearest class's value."""
        self.tracker.reset()
        self.formation.reset()
        self.hysteresis.reset()
        self.obstacle_impedance.reset()
        if self.escape is not None:
            self.escape.reset()
        if self.slot_assignment is not None:
            self.slot_assignment.reset()
        self.separation.value_m = self.initial_separation_m(state.pos_m[0, :2])
        self.leader.reset(state.pos_m[0, :2])
        self._prev_leader = None
        self._prev_t = None
        self._leader_vel = np.zeros(3)
        self._prev_centres, self._prev_centres_t, self._obstacle_vel = None, None, None
        self.people.reset()
        self.yielding[:] = False
        self.lanes.reset()
        self.lane_slots.reset()
        self.gaps.reset()

    def _leader_velocity(self, leader_m: np.ndarray, t_s: float) -> np.ndarray:
        if self._prev_leader is not None and self._prev_t is not None and t_s > self._prev_t:
            self._leader_vel = (leader_m - self._prev_leader) / (t_s - self._prev_t)
        if self._prev_t is None or t_s > self._prev_t:
            self._prev_leader, self._prev_t = leader_m.copy(), t_s
        return self._leader_vel

    def _obstacle_velocity(self, centres: np.ndarray, t_s: float) -> np.ndarray | None:
        """(O, 2) finite-difference obstacle velocities, or None while every obstacle stands still."""
        if self._prev_centres is not None and self._prev_centres_t is not None and t_s > self._prev_centres_t:
            self._obstacle_vel = (centres - self._prev_centres) / (t_s - self._prev_centres_t)
        if self._prev_centres_t is None or t_s > self._prev_centres_t:
            self._prev_centres, self._prev_centres_t = np.array(centres, float), t_s
        if self._obstacle_vel is None or not np.any(self._obstacle_vel):
            return None
        return self._obstacle_vel

    def _geometry(self, pos: np.ndarray, apf_point: np.ndarray, centres: np.ndarray, t_s: float):
        """Distances and normals of [APF point, goal, followers] to the obstacles, in one batched query.

        Returns (2 + F, O) distances and (2 + F, O, 2) normals now, and for moving obstacles also the
        followers' (F, O) and (F, O, 2) ones at the obstacles' look-ahead positions (None if all stand still).
        """
        points = np.vstack([apf_point[None, :], self.tracker.goal_m[None, :], pos[1:, :2]])
        imp = self.config.obstacle_impedance
        moving = self._obstacle_velocity(centres, t_s) if imp.min_clearance_m > 0 else None
        if moving is None:
            dist, normal = self.field.query(points, centres)
            return dist, normal, None, None
        ahead = centres + moving * imp.obstacle_lookahead_s
        dist, normal = self.field.query_batched(np.stack([points, points]), np.stack([centres, ahead]))
        return dist[0], normal[0], dist[1, 2:], normal[1, 2:]

    def _with_walls(self, xy: np.ndarray, dist: np.ndarray, normal: np.ndarray):
        """Append the arena's four walls (inward normals) to the (F, K) distances and (F, K, 2) normals."""
        a = self.arena
        walls = np.stack([xy[:, 0], a.width_m - xy[:, 0], xy[:, 1], a.height_m - xy[:, 1]], axis=1)
        inward = np.broadcast_to(_WALL_NORMALS, (xy.shape[0], 4, 2))
        return np.hstack([dist, walls]), np.concatenate([normal, inward], axis=1)

    def _safe_targets(
        self,
        xy: np.ndarray,
        pos: np.ndarray,
        leader_sp_xy: np.ndarray,
        f_dist: np.ndarray,
        f_normal: np.ndarray,
        centres: np.ndarray,
        pair_sep: np.ndarray,
    ) -> np.ndarray:
        """(F, 2) follower targets after the safety projections, alternated (the obstacle clearance wins)."""
        cfg = self.config
        for _ in range(cfg.safety_rounds):
            xy = enforce_separation(
                xy,
                pos[1:, :2],
                pos[0, :2],
                leader_sp_xy,
                cfg.formation.min_separation_m,
                pair_separation_m=pair_sep,
                leader_mode=cfg.formation.leader_clearance,
                slide_cap_m=cfg.formation.escape_slide_m,
                repulsion_gain=cfg.formation.pair_repulsion_gain,
            )
            xy = keep_clear(
                xy,
                pos[1:, :2],
                f_dist,
                f_normal,
                cfg.obstacle_impedance.min_clearance_m,
                iterations=16,
                slide=self._slidable(xy, centres, f_dist.shape[1]),
                slide_cap_m=cfg.obstacle_impedance.escape_slide_m,
            )
        return xy

    def _assigned_slot_targets(
        self, pos: np.ndarray, centres: np.ndarray, sep: float, angles_rad: np.ndarray, t_s: float
    ):
        """Each follower's goal slot (F, 2), its offset from the formation circle point around the measured
        leader (F, 2, reported as the slot's displacement, so the success rule measures this slot) and the
        (F, F) pair separations of the slots (latched at the first call, see ``slot_assignment``).

        The layout starts from the (F,) formation angles in use (turned clear of the walkers' lanes, see
        :attr:`slot_angles_rad`) and keeps its slots clear of the lanes known at ``t_s``."""
        unit = formation_offsets_m(self.angles_rad, 1.0)[:, :2]
        if not self.slot_assignment.latched:
            goal = self.tracker.goal_m
            circle = goal[None, :] + sep * formation_offsets_m(angles_rad, 1.0)[:, :2]
            dist, normal = self.field.query(circle, centres) if self.field.num_obstacles else (None, None)
            wanted = circle
            if dist is not None:
                imp = self.obstacle_impedance
                wanted = circle + rest_deflection_m(
                    dist,
                    normal,
                    imp.d_def,
                    imp.m,
                    imp.k,
                    imp.config.horizon_s or self.config.dt_s,
                    imp.config.cap_at_penetration,
                )
            slots = self.slot_assignment.latch(goal, wanted, pos[1:, :2], centres, self._lane_distance(t_s))
        else:
            slots = self.slot_assignment.update(pos[1:, :2])
        gap = np.linalg.norm(slots[:, None, :] - slots[None, :, :], axis=2)
        pair_sep = np.minimum(self.config.formation.min_separation_m, 0.8 * gap)
        return slots, slots - (pos[0, :2][None, :] + sep * unit), pair_sep

    def _lane_distance(self, t_s: float):
        """Map of (S, 2) points to their (S,) surface distance from the nearest walker's lane known at ``t_s``
        (None: people handling is off or no lane is known)."""
        if not self.config.people.enabled:
            return None
        known = self.lanes.known(t_s, self.config.people.lane_slots.lane_memory_s)
        if not known.any():
            return None
        radius = self._radius[known]
        return lambda xy: self.lanes.distance_m(xy, known, radius).min(axis=1)

    def _slidable(self, targets_xy_m: np.ndarray, centres: np.ndarray, num_constraints: int) -> np.ndarray:
        """(F, K) bool: follower j may go around obstacle k, as its target is clear of that obstacle.

        Only the obstacles now (the first O of the K constraints) qualify; look-ahead positions and walls
        never do, so a slot outside the arena or inside an obstacle is not chased around it.
        """
        out = np.zeros((targets_xy_m.shape[0], num_constraints), bool)
        if self.field.num_obstacles and self.config.obstacle_impedance.escape_slide_m > 0.0:
            dist, _ = self.field.query(targets_xy_m, centres)
            out[:, : self.field.num_obstacles] = dist >= self.config.obstacle_impedance.min_clearance_m
        return out

    def _walkers(self, centres: np.ndarray, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Tracked walkers (centres (P, 2), velocities (P, 2), radii (P,)), or None (none, or layer off)."""
        if not self.config.people.enabled or self.field.num_obstacles == 0:
            return None
        vel = self.people.update(centres, t_s)
        moving = np.hypot(vel[:, 0], vel[:, 1]) > self.config.people.moving_speed_m_s
        self._walking = moving
        self.lanes.update(centres, vel, moving, t_s)
        if self.config.people.gap_acceptance.enabled:
            self.gaps.observe(centres, vel, moving, t_s)
        if not moving.any():
            return None
        return np.asarray(centres, float)[moving], vel[moving], self._radius[moving]

    def _reference_clear(self, xy: np.ndarray, centres: np.ndarray) -> np.ndarray:
        """(2,) the leader's setpoint pushed out to ``people.static_clearance_m`` from the obstacles not walking
        now (a few passes along the outward normal of the nearest); the reference follows it."""
        still = ~self._walking
        if not still.any():
            return xy
        clearance = self.config.people.static_clearance_m
        out = np.asarray(xy, float)[:2].copy()
        for _ in range(4):
            d, n = self.field.query(out[None], centres)
            d, n = d[0][still], n[0][still]
            k = int(np.argmin(d))
            if d[k] >= clearance:
                break
            out = out + (clearance - d[k]) * n[k]
        self.leader.reference_m = out.copy()
        return out

    def _static_gap(self, centres: np.ndarray):
        """Callable: (N, 2) points -> (N,) smallest surface distance from the obstacles not walking now (the
        yield's stopping-trajectory check, ``control.people.choose_safe_velocity``)."""
        still = ~self._walking

        def gap(points_m: np.ndarray) -> np.ndarray:
            if not still.any():
                return np.full(len(points_m), np.inf)
            return self.field.query(points_m, centres)[0][:, still].min(axis=1)

        return gap

    def _speed_caps(self, dist: np.ndarray) -> np.ndarray:
        """(D,) speed allowed to each drone by the per-class limits (inf: none), from (D, O) distances."""
        people = self.config.people
        if not (people.enabled and people.speed_limits) or not np.isfinite(self._speed_limit).any():
            return np.full(dist.shape[0], np.inf)
        return speed_cap_m_s(dist, self._speed_limit, self._speed_radius, self.config.people.braking_m_s2)

    def _yield_cap(self, cap_m_s: float | None) -> float:
        """Speed a yield may fly at: the class cap, raised to ``yield_speed_m_s``, within the APF limit."""
        top = self.config.apf.max_speed_m_s
        if cap_m_s is None or not np.isfinite(cap_m_s):
            return top
        return min(top, max(cap_m_s, self.config.people.yield_speed_m_s))

    def _gap_velocities(
        self,
        xy: np.ndarray,
        dest: np.ndarray,
        vel: np.ndarray,
        centres: np.ndarray,
        t_s: float,
        first: int,
        replace_crossing: bool = False,
    ) -> np.ndarray:
        """(N, 2) commands of drones ``first..`` after gap acceptance (``control.gap_acceptance``)."""
        people = self.config.people
        walkers = (centres, self.people.velocity_m_s, self._radius)
        return self.gaps.velocities_m_s(
            xy, dest, vel, walkers, people.min_separation_m, people.braking_m_s2, t_s, first, replace_crossing
        )

    def _back_direction(self) -> np.ndarray | None:
        """Unit (2,) vector back along the path at the current waypoint (None on a one-point path)."""
        wp, i = self.tracker.waypoints_m, self.tracker.index
        tangent = wp[min(i + 1, len(wp) - 1)] - wp[max(i - 1, 0)]
        norm = float(np.hypot(tangent[0], tangent[1]))
        return None if norm < 1e-9 else -tangent / norm

    def _people_filter(
        self,
        xy: np.ndarray,
        pos: np.ndarray,
        vel: np.ndarray,
        walkers: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
        caps: np.ndarray,
        dist: np.ndarray,
        normal: np.ndarray,
        centres: np.ndarray,
    ) -> np.ndarray:
        """Follower targets after the yield check against walkers and the per-class speed caps (F, 2)."""
        people = self.config.people
        lead = people.follower_lead_s
        out = np.asarray(xy, float).copy()
        if walkers is not None:
            static_gap = self._static_gap(centres)
            for j in range(self.num_followers):
                x = pos[1 + j, :2]
                braking = x + vel[1 + j, :2] * 0.25
                v, yielded = choose_safe_velocity(
                    np.stack([x, braking]),
                    (out[j] - x) / lead,
                    *walkers,
                    people,
                    static_dist_m=dist[j][~self._walking],
                    static_normal=normal[j][~self._walking],
                    max_speed_m_s=self._yield_cap(float(caps[j])),
                    static_gap_m=static_gap,
                    drone_vel_m_s=vel[1 + j, :2],
                )
                self.yielding[1 + j] = yielded
                out[j] = x + v * lead
        if not np.isfinite(caps).any():
            return out
        yield_caps = np.array([self._yield_cap(float(c)) for c in caps])
        if self._approach_mode:  # approach speed within the limit, speed within the yield speed
            steady = ~self.yielding[1:]
            if steady.any():
                v = (out[steady] - pos[1:, :2][steady]) / lead
                v = self._limit_approach(v, dist[steady], normal[steady])
                out[steady] = pos[1:, :2][steady] + v * lead
            return clamp_steps(out, pos[1:, :2], yield_caps, lead)
        return clamp_steps(out, pos[1:, :2], np.where(self.yielding[1:], yield_caps, caps), lead)

    @property
    def _approach_mode(self) -> bool:
        """The per-class limits bound each drone's approach speed (``PeopleConfig.speed_limit_mode``)."""
        people = self.config.people
        return people.enabled and people.speed_limits and people.speed_limit_mode == "approach"

    def _limit_approach(self, vel: np.ndarray, dist: np.ndarray, normal: np.ndarray) -> np.ndarray:
        """(D, 2) velocities with the approach speed towards each obstacle within its class's limit."""
        return limit_approach_speed(
            vel,
            dist,
            normal,
            self._speed_limit,
            self._speed_radius,
            self.config.people.braking_m_s2,
            guarded=~self._walking,
        )

    @property
    def slot_angles_rad(self) -> np.ndarray:
        """(F,) formation angles in use: the scenario's, or near the goal an orientation clear of the lanes of
        the people walking there (:mod:`~impedance_diffusion.control.lane_slots`)."""
        return self.lane_slots.angles_rad.copy()

    def _formation_angles(
        self, leader_xy: np.ndarray, centres: np.ndarray, sep: float, t_s: float
    ) -> np.ndarray:
        """(F,) formation angles this step (see :attr:`slot_angles_rad`)."""
        people, slots = self.config.people, self.lane_slots
        if not (people.enabled and people.lane_slots.enabled) or self.num_followers == 0:
            return self.angles_rad
        known = self.lanes.known(t_s, people.lane_slots.lane_memory_s)
        goal = self.tracker.goal_m
        to_goal = float(np.hypot(leader_xy[0] - goal[0], leader_xy[1] - goal[1]))
        near = self.tracker.at_final and to_goal <= people.lane_slots.trigger_distance_m
        if known.any() and (slots.active or near):
            slots.active = True
            xy = candidate_slots_m(goal, slots.candidates, sep)  # (K, F, 2)
            flat = xy.reshape(-1, 2)
            lane = self.lanes.distance_m(flat, known, self._radius[known]).reshape(*xy.shape[:2], -1)
            static = None
            if (~known).any():
                static = self.field.query(flat, centres)[0][:, ~known].reshape(*xy.shape[:2], -1)
            size = None if self.arena is None else (self.arena.width_m, self.arena.height_m)
            slots.choose(slot_margin_m(xy, lane, static, size, people.lane_slots))
        return slots.advance(sep, self.config.dt_s)

    def _active(self, dist_apf: np.ndarray) -> tuple[int, str, float, float, np.ndarray]:
        """Active obstacle (nearest to the APF point), its class, tolerance, separation and the hard link."""
        if dist_apf.shape[0] == 0:
            d = self._default
            return (
                -1,
                self.config.default_class,
                d.global_path_tolerance_m,
                d.separation_distance_m,
                self._default_dd,
            )
        i = int(np.argmin(dist_apf))
        hard = self._dd[i] if not self._soft[i] else self._hard_fallback
        return i, self.field.kinds[i], float(self._tolerance[i]), float(self._separation[i]), hard

    def step(self, state: SwarmState, obstacle_xy_m: np.ndarray | None = None) -> ControlOutput:
        """Setpoints for the measured ``state``; ``obstacle_xy_m``: (O, 2) centres (time-0 ones if None)."""
        cfg, dt = self.config, self.config.dt_s
        pos = np.asarray(state.pos_m, float)
        centres = self.field.base_xy_m if obstacle_xy_m is None else np.asarray(obstacle_xy_m, float)
        leader = pos[0]
        apf_point = self.leader.apf_point(leader[:2])
        dist, normal, ahead_dist, ahead_normal = self._geometry(pos, apf_point, centres, state.t_s)
        active, active_class, tol, sep_target, hard = self._active(dist[0])

        # Leader: APF towards the current waypoint, limited, turned into a setpoint.
        waypoint = self.tracker.update(apf_point, tol)
        goal = self.tracker.goal_m
        radius = np.full(self.field.num_obstacles, cfg.apf.safety_radius_m)
        if cfg.apf.cap_safety_radius_at_path and self.field.num_obstacles:
            radius = path_safety_radius_m(
                self._waypoint_clearance, self.tracker.index, cfg.apf.waypoint_spacing_m, cfg.apf
            )
        if self.tracker.at_final and cfg.apf.cap_safety_radius_at_goal:
            radius = np.minimum(radius, goal_safety_radius_m(dist[1], cfg.apf))
        reach = np.where(  # a walker's class without a speed-limit radius: its deflection radius
            self._walking, np.maximum(self._speed_radius, self.deflection_radius_m), self._speed_radius
        )
        lag_free = compensates_lag(dist[0], self._soft, reach, cfg.apf)
        desired = apf_velocity(
            apf_point,
            waypoint,
            dist[0],
            normal[0],
            cfg.apf,
            radius,
            self.tracker.at_final,
            goal_m=goal if lag_free else None,
        )
        walkers = self._walkers(centres, state.t_s)
        caps = self._speed_caps(dist[[0, *range(2, dist.shape[0])]])  # (1 + F,) leader (APF point), followers
        swarm_cap = float(caps.min()) if np.isfinite(caps).any() else None
        yielded = False
        if walkers is not None:
            desired = desired + ttc_repulsion(apf_point, self.leader.velocity_m_s, *walkers, cfg.people)
        if (
            self._approach_mode
        ):  # each drone's own approach speed within the limit, its speed within the yield's
            swarm_cap = self._yield_cap(float(caps[0])) if np.isfinite(caps[0]) else None
            desired = self._limit_approach(desired[None], dist[:1], normal[:1])[0]
        if cfg.people.enabled and cfg.people.gap_acceptance.enabled:  # wait before a lane, cross in a gap
            gap_v = self._gap_velocities(leader[None, :2], goal[None], desired[None], centres, state.t_s, 0)
            desired = gap_v[0] if self.gaps.state[0] != 0 else desired
        if walkers is not None:
            braking = leader[:2] + np.asarray(state.vel_m_s, float)[0, :2] * 0.25
            desired, yielded = choose_safe_velocity(
                np.stack([leader[:2], apf_point, braking]),
                self.leader.limited(desired, swarm_cap),
                *walkers,
                cfg.people,
                back_dir=self._back_direction(),
                static_dist_m=dist[0][~self._walking],
                static_normal=normal[0][~self._walking],
                max_speed_m_s=self._yield_cap(swarm_cap),
                static_gap_m=self._static_gap(centres),
                drone_vel_m_s=np.asarray(state.vel_m_s, float)[0, :2],
            )
        self.yielding[0] = yielded
        still_dist, still_normal = self.field.query(leader[None, :2], centres)  # for the braking check
        sp_xy = self.leader.update(
            leader[:2],
            desired,
            self._yield_cap(swarm_cap) if yielded else swarm_cap,
            yielding=yielded,
            compensate_lag=lag_free,
            still_dist_m=still_dist[0][~(self._walking | self._soft)],
            still_normal=still_normal[0][~(self._walking | self._soft)],
            drone_velocity_m_s=np.asarray(state.vel_m_s, float)[0, :2],
        )
        if yielded:  # a yield's setpoint keeps clear of the static obstacles (the drone follows it)
            sp_xy = self._reference_clear(sp_xy, centres)
        goal_reached = bool(np.hypot(leader[0] - goal[0], leader[1] - goal[1]) <= cfg.apf.goal_tolerance_m)
        leader_sp = np.array([sp_xy[0], sp_xy[1], self.altitude_m])

        # Followers: hysteresis on the distance to the nearest soft obstacle selects each formation link.
        f_dist, f_normal = dist[2:], normal[2:]
        links = np.broadcast_to(hard, (self.num_followers, 3)).copy()
        if self._soft_idx.size:
            soft_dist = f_dist[:, self._soft_idx]
            human = self.hysteresis.update(soft_dist.min(axis=1))
            nearest_soft = self._soft_idx[np.argmin(soft_dist, axis=1)]
            links[human] = self._dd[nearest_soft[human]]
        else:
            human = self.hysteresis.update(np.full(self.num_followers, np.inf))
        v_lead = self._leader_velocity(leader, state.t_s)
        bz = self.formation.step(v_lead, links[:, 0], links[:, 1], links[:, 2], dt)
        sep = self.separation.update(max(sep_target, self.min_radius_m), dt)
        anchor = (
            leader_sp
            if cfg.formation.anchor == "setpoint"
            else np.array([leader[0], leader[1], self.altitude_m])
        )
        angles = self._formation_angles(leader[:2], centres, sep, state.t_s)
        turned = formation_offsets_m(angles, sep) - formation_offsets_m(self.angles_rad, sep)  # (F, 3)
        targets = anchor + bz + formation_offsets_m(angles, sep)

        # Drone--obstacle impedance, then the safety projections (drones, then obstacles: obstacles win).
        if cfg.obstacle_impedance.evaluate_at == "target":
            t_dist, t_normal = self.field.query(targets[:, :2], centres)
        else:
            t_dist, t_normal = f_dist, f_normal
        deflection = self.obstacle_impedance.step(t_dist, t_normal, dt)
        xy = targets[:, :2] + deflection.displacement_m
        if ahead_dist is not None:
            f_dist = np.hstack([f_dist, ahead_dist])
            f_normal = np.concatenate([f_normal, ahead_normal], axis=1)
        if self.arena is not None:
            f_dist, f_normal = self._with_walls(pos[1:, :2], f_dist, f_normal)
        slot_gap = self._slot_gap
        if turned.any():  # the formation turns at the goal: its slots and their spacing
            unit = formation_offsets_m(angles, 1.0)[:, :2]
            slot_gap = np.linalg.norm(unit[:, None, :] - unit[None, :, :], axis=2)
        pair_sep = np.minimum(cfg.formation.min_separation_m, 0.8 * sep * slot_gap)
        slot_offset = deflection.displacement_m + turned[:, :2]  # reported as the slot: x_L + r_j + u_j
        assignment = self.slot_assignment
        if assignment is not None and assignment.active and (goal_reached or assignment.latched):
            xy, slot_offset, pair_sep = self._assigned_slot_targets(pos, centres, sep, angles, state.t_s)
        if cfg.people.enabled and cfg.people.gap_acceptance.enabled and self.field.num_obstacles:
            lead = cfg.people.follower_lead_s
            x_f = pos[1:, :2]
            gap_v = self._gap_velocities(x_f, xy, (xy - x_f) / lead, centres, state.t_s, 1, True)
            gap_xy = x_f + gap_v * lead
            xy = np.where((self.gaps.state[1:] != 0)[:, None], gap_xy, xy)  # free followers: untouched
        wanted = xy
        xy = self._safe_targets(wanted, pos, sp_xy, f_dist, f_normal, centres, pair_sep)
        if self.escape is not None:  # a follower blocked for a while takes a grid path around
            detour = self.escape.update(wanted, xy, pos[1:, :2], centres, leader[:2])
            if detour is not None:
                xy = self._safe_targets(detour, pos, sp_xy, f_dist, f_normal, centres, pair_sep)
        if walkers is not None or np.isfinite(caps[1:]).any():  # people layer, then obstacle clearance again
            xy = self._people_filter(
                xy, pos, np.asarray(state.vel_m_s, float), walkers, caps[1:], dist[2:], normal[2:], centres
            )
            xy = self._safe_targets(xy, pos, sp_xy, f_dist, f_normal, centres, pair_sep)  # drones, obstacles
        targets[:, :2] = xy
        targets[:, 2] = self.altitude_m
        return ControlOutput(
            setpoints_m=np.vstack([leader_sp[None, :], targets]),
            velocity_cmd_m_s=self.leader.velocity_m_s.copy(),
            leader_velocity_m_s=v_lead.copy(),
            waypoint_index=self.tracker.index,
            waypoint_m=waypoint.copy(),
            active_obstacle=active,
            active_class=active_class,
            separation_m=sep,
            human_mode=human,
            deflection_m=slot_offset,
            pair_deflection_m=deflection.pair_displacement_m,
            goal_reached=goal_reached,
        )
