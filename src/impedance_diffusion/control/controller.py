"""The swarm controller: one step is the leader's chain of stages, then the followers' chain, over one view.

:class:`SwarmController` builds, at construction, the two ordered lists of stages its settings ask for, and
each :meth:`SwarmController.step` reads (the names are the stage classes):

1. **view** (:class:`~impedance_diffusion.control.view.StepView`): one batched obstacle query of the APF
   point, the goal, the followers and the leader; the active obstacle; the people model's walkers;
2. **leader**: FollowWaypoint, ApfCommand, [TtcRepulsion, ApproachLimit, LeaderGapAcceptance, LeaderYield],
   LeaderSetpoint, [YieldClearance], ShapeLeaderSetpoint; with ``PeopleConfig.space_time`` on (the default) and
   people in the scene, LeaderSpaceTime (:mod:`~impedance_diffusion.control.people.space_time`) takes the place of
   TtcRepulsion and LeaderGapAcceptance (until someone walks fast), and PlannedApproachLimit holds its command to
   the standing obstacles' approach limits, before the yield, which stays as the last check (it lets a plan
   whose trip keeps clear of the walkers fly as it is);
3. **followers**: FormationLinks, FormationDynamics, [LaneSlotTurn], FormationTargets, ObstacleDeflection,
   [GoalSlots], [FollowerGapAcceptance], SafetyProjection, [Escape], [FollowerYield], ShapeFollowerSetpoints
   (the shaping stages: :mod:`~impedance_diffusion.control.shaping`);
4. the :class:`~impedance_diffusion.control.state.ControlOutput` of both, with the step's events (yields,
   escapes, lane waits and crossings that began or ended): the flight loop reads the output, never the
   controller's attributes, and re-plans through :meth:`SwarmController.replace_path`.

Bracketed stages are in the lists when their settings enable them (people stages:
:mod:`~impedance_diffusion.control.people.stages`; the rest in :mod:`~impedance_diffusion.control.leader` and
:mod:`~impedance_diffusion.control.followers`). With ``ObstacleImpedanceConfig()`` (``horizon_s=None``)
and ``Clearances(obstacle_m=0)`` the drone--obstacle step is the paper's literal equation with no projection; the
default config uses a 0.3 s deflection horizon and a 0.15 m clearance, the settings that fly the paper's 20
configurations without contact. The parameters of every obstacle are read once, at construction, into the
obstacle table (:class:`~impedance_diffusion.control.obstacles.ObstacleTable`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace

import numpy as np

from impedance_diffusion.control.apf import WAYPOINT_SPACING_M, APFConfig, LeaderCommand
from impedance_diffusion.control.clearances import Clearances
from impedance_diffusion.control.drone import DroneModel
from impedance_diffusion.control.followers import stages as follow
from impedance_diffusion.control.followers.escape import EscapeConfig, FollowerEscape
from impedance_diffusion.control.followers.slot_assignment import SlotAssignment, SlotAssignmentConfig
from impedance_diffusion.control.formation import (
    MIN_SLOT_SPACING_M,
    FormationConfig,
    FormationImpedance,
    SeparationFilter,
    min_formation_radius_m,
)
from impedance_diffusion.control.hysteresis import HysteresisConfig, HysteresisSwitch
from impedance_diffusion.control.leader import stages as lead
from impedance_diffusion.control.obstacle_impedance import ObstacleImpedance, ObstacleImpedanceConfig
from impedance_diffusion.control.obstacles import ObstacleTable
from impedance_diffusion.control.parameter_source import ParameterSource
from impedance_diffusion.control.people import stages as people
from impedance_diffusion.control.people.gap_acceptance import CROSS, FREE, WAIT
from impedance_diffusion.control.people.lane_slots import LaneSlots
from impedance_diffusion.control.people.model import PeopleModel
from impedance_diffusion.control.people.space_time import SpaceTimePlanner
from impedance_diffusion.control.people.tracks import ObstacleTracks
from impedance_diffusion.control.people.yielding import PeopleConfig
from impedance_diffusion.control.route import Route
from impedance_diffusion.control.shaping import (
    SetpointShaper,
    ShapeFollowerSetpoints,
    ShapeLeaderSetpoint,
    ShapingConfig,
    feed_forward_3d,
)
from impedance_diffusion.control.stage import run_chain
from impedance_diffusion.control.state import ControlEvent, ControlOutput, transitions
from impedance_diffusion.control.view import ViewBuilder
from impedance_diffusion.swarm_state import SwarmState
from impedance_diffusion.validation import check_fields, check_instance, check_range
from impedance_diffusion.world.obstacle_field import ObstacleField
from impedance_diffusion.world.scenario import Arena

logger = logging.getLogger(__name__)

#: Highest control rate accepted (Hz); a flight's log holds max_time_s x rate steps.
MAX_CONTROL_RATE_HZ = 500.0
#: Deflection horizon of the default controller (see ``obstacle_impedance``); None would be the paper's dt.
DEFAULT_DEFLECTION_HORIZON_S = 0.30
#: Class used for tolerance and separation when the scenario has no obstacle.
DEFAULT_CLASS = "cylinder"
#: Class whose drone--drone link is the hard set while the active class is soft.
HARD_CLASS = "cylinder"
#: The leader's setpoint keeps this gap between its body and every follower's (surface to surface, m; or the gap
#: they have now where it is smaller): a follower that a wall, an obstacle or a person's separation holds cannot
#: get out of the leader's way (:class:`~impedance_diffusion.control.leader.stages.KeepOffFollowers`).
LEADER_FOLLOWER_GAP_M = 0.10


@dataclass(frozen=True)
class ControllerConfig:
    """Settings of the whole swarm controller.

    Attributes:
        control_rate_hz: control frequency (paper: 24 Hz).
        drone: what every stage assumes about the drones (tracking lag, braking deceleration, acceleration
            limit).
        clearances: the safety margins (follower targets from obstacles and walls, goal slots).
        apf: leader tracking.
        formation: formation impedance.
        obstacle_impedance: drone--obstacle impedance; the default uses a deflection horizon of
            :data:`DEFAULT_DEFLECTION_HORIZON_S` and caps each push at its penetration
            (``ObstacleImpedanceConfig()`` is the paper's literal ``dt``).
        human_hysteresis: NearHuman thresholds.
        escape: grid paths for followers whose way to the slot is blocked
            (:mod:`~impedance_diffusion.control.followers.escape`; needs the arena).
        people: the layer for people who move and the per-class speed limits
            (:mod:`~impedance_diffusion.control.people`).
        slot_assignment: free slots at the goal assigned to the followers jointly once the leader is there
            (:mod:`~impedance_diffusion.control.followers.slot_assignment`; needs the arena).
        shaping: the limits of every drone's setpoint (:mod:`~impedance_diffusion.control.shaping`).
    """

    control_rate_hz: float = 24.0
    drone: DroneModel = field(default_factory=DroneModel)
    clearances: Clearances = field(default_factory=Clearances)
    apf: APFConfig = field(default_factory=APFConfig)
    formation: FormationConfig = field(default_factory=FormationConfig)
    obstacle_impedance: ObstacleImpedanceConfig = field(
        default_factory=lambda: ObstacleImpedanceConfig(
            horizon_s=DEFAULT_DEFLECTION_HORIZON_S, cap_at_penetration=True
        )
    )
    human_hysteresis: HysteresisConfig = field(default_factory=HysteresisConfig)
    people: PeopleConfig = field(default_factory=PeopleConfig)
    escape: EscapeConfig = field(default_factory=EscapeConfig)
    slot_assignment: SlotAssignmentConfig = field(default_factory=SlotAssignmentConfig)
    shaping: ShapingConfig = field(default_factory=ShapingConfig)

    def __post_init__(self) -> None:
        check_fields(self, check_range, ("control_rate_hz",), 0.0, MAX_CONTROL_RATE_HZ, low_open=True)
        check_fields(self, check_instance, ("drone",), DroneModel)
        check_fields(self, check_instance, ("clearances",), Clearances)
        check_fields(self, check_instance, ("apf",), APFConfig)
        check_fields(self, check_instance, ("formation",), FormationConfig)
        check_fields(self, check_instance, ("obstacle_impedance",), ObstacleImpedanceConfig)
        check_fields(self, check_instance, ("human_hysteresis",), HysteresisConfig)
        check_fields(self, check_instance, ("people",), PeopleConfig)
        check_fields(self, check_instance, ("escape",), EscapeConfig)
        check_fields(self, check_instance, ("slot_assignment",), SlotAssignmentConfig)
        check_fields(self, check_instance, ("shaping",), ShapingConfig)

    @property
    def dt_s(self) -> float:
        return 1.0 / self.control_rate_hz


class SwarmController:
    """Stateful controller of one leader and F followers: two chains of stages over one view per step.

    Args:
        field_: obstacle geometry.
        path_m: (M, 2) global path, start to goal.
        parameters: per-class impedance parameters.
        angles_rad: (F,) formation angles theta_j.
        altitude_m: flight altitude of every setpoint.
        config: settings.
        arena: when given, its walls are kept ``Clearances.obstacle_m`` away from follower targets like obstacles (so
            the geofence never has to clip two targets onto the same spot), and the escape and the goal slots
            plan on its grid.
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
        cfg = self.config = config or ControllerConfig()
        self.field = field_
        self.angles_rad = np.asarray(angles_rad, float).reshape(-1)
        self.num_followers = f = self.angles_rad.size
        self.altitude_m = float(altitude_m)
        dt = cfg.dt_s
        table = self.table = ObstacleTable.build(parameters, field_, DEFAULT_CLASS, HARD_CLASS)
        self.route = Route(path_m, field_, WAYPOINT_SPACING_M, table.soft)
        self.min_radius_m = min_formation_radius_m(self.angles_rad, MIN_SLOT_SPACING_M)
        drone = cfg.drone
        pcfg = replace(
            cfg.people,
            min_separation_m=max(cfg.people.min_separation_m, table.person_keep_m(drone.radius_m)),
        )
        self.tracks = ObstacleTracks(field_.num_obstacles)
        self.people = PeopleModel(self.tracks, 1 + f, pcfg, drone) if pcfg.enabled else None
        limits = people.SpeedLimits(table, pcfg, cfg.apf.max_speed_m_s)
        with_limits = pcfg.enabled and pcfg.speed_limits
        imp = cfg.obstacle_impedance
        self.view = ViewBuilder(
            field_,
            table,
            arena,
            self.tracks,
            self.people is not None,
            DEFAULT_CLASS,
            drone.tracking_lag_s if cfg.clearances.obstacle_m > 0 else None,
            cfg.apf.goal_tolerance_m,
            limits.caps_m_s if with_limits and table.has_speed_limits else None,
        )
        self.leader = LeaderCommand(cfg.apf, dt, drone)
        gaps = pcfg.enabled and pcfg.gap_acceptance.enabled
        walkers = self.people is not None
        planned = walkers and pcfg.space_time and arena is not None and "human" in table.kinds
        # a person's protective separation, centre to surface: the followers' targets keep it, and with the
        # space-time plan their shaped setpoints too (measured there; without it a yield timed out)
        person_keep = np.where(
            table.min_clearance_m > 0.0,
            table.min_clearance_m + drone.radius_m + cfg.clearances.person_extra_m,
            0.0,
        )
        self.shaper = SetpointShaper(1 + f, cfg.shaping, dt, person_keep if planned else None)
        self.space_time = self._space_time_stage(arena) if planned else None
        self.leader_stages = tuple(
            stage
            for stage, wanted in (
                (lead.FollowWaypoint(self.route), True),
                (lead.ApfCommand(self.route, table, cfg.apf, drone), True),
                (people.UnlessPlanned(people.TtcRepulsion(self.leader, pcfg), self.space_time), walkers),
                (people.ApproachLimit(limits), with_limits),
                (
                    people.UnlessPlanned(
                        people.LeaderGapAcceptance(self.people, table, pcfg), self.space_time
                    ),
                    gaps,
                ),
                (self.space_time, planned),
                (
                    people.PlannedApproachLimit(limits, self.leader, drone.tracking_lag_s, self.space_time),
                    planned and with_limits,
                ),
                (people.LeaderYield(self.route, self.leader, limits, pcfg, drone, self.space_time), walkers),
                (lead.LeaderSetpoint(self.leader, table), True),
                (people.YieldClearance(self.leader, pcfg), walkers),
                (
                    lead.KeepOffFollowers(
                        self.leader,
                        LEADER_FOLLOWER_GAP_M + 2 * drone.radius_m,
                        drone.tracking_lag_s if planned else 0.0,
                    ),
                    f > 0 and LEADER_FOLLOWER_GAP_M > 0.0,
                ),
                (ShapeLeaderSetpoint(self.shaper, self.leader), True),
            )
            if wanted
        )
        self.obstacle_impedance = ObstacleImpedance(
            f, table.deflection_m, *table.drone_obstacle.T, cfg.obstacle_impedance
        )
        self.deflection = follow.ObstacleDeflection(self.obstacle_impedance, dt, drone.tracking_lag_s)
        self.hysteresis = HysteresisSwitch(f, cfg.human_hysteresis)
        self.formation = FormationImpedance(f, cfg.formation)
        self.separation = SeparationFilter(
            table.default.separation_distance_m, cfg.formation.separation_rate_m_s
        )
        self.lane_slots = LaneSlots(self.angles_rad, pcfg.lane_slots)
        project = follow.TargetProjection(
            cfg.formation,
            imp,
            cfg.clearances.obstacle_m,
            field_.num_obstacles,
            keep_m=person_keep,
        )
        extra = project.obstacle_clearance_m - cfg.clearances.obstacle_m  # how much farther people are kept
        self.escape = FollowerEscape(f, field_, arena, cfg.escape, dt, extra) if arena is not None else None
        self.slot_assignment = (
            SlotAssignment(field_, arena, cfg.slot_assignment, dt, cfg.clearances, extra)
            if arena is not None
            else None
        )
        self.follower_stages = tuple(
            stage
            for stage, wanted in (
                (follow.FormationLinks(table, self.hysteresis), True),
                (follow.FormationDynamics(self.formation, self.separation, self.min_radius_m, dt), True),
                (
                    people.LaneSlotTurn(
                        self.people,
                        self.lane_slots,
                        self.route,
                        table,
                        arena,
                        pcfg,
                        dt,
                        cfg.clearances.lane_m,
                    ),
                    walkers and pcfg.lane_slots.enabled and f > 0,
                ),
                (follow.FormationTargets(self.angles_rad, cfg.formation), True),
                (self.deflection, True),
                (
                    follow.GoalSlots(
                        self.slot_assignment,
                        self.route,
                        self.obstacle_impedance,
                        self.angles_rad,
                        self._lane_distance,
                        cfg.formation.min_separation_m,
                        dt,
                    ),
                    self.slot_assignment is not None,
                ),
                (
                    people.FollowerGapAcceptance(self.people, table, pcfg, drone),
                    gaps and field_.num_obstacles > 0,
                ),
                (follow.SafetyProjection(project), True),
                (follow.Escape(self.escape, project), self.escape is not None),
                (people.FollowerYield(limits, project, pcfg, drone), walkers),
                (ShapeFollowerSetpoints(self.shaper, cfg.formation.min_separation_m, self.leader), True),
            )
            if wanted
        )
        self._yielding = np.zeros(1 + f, dtype=bool)
        self._escaping = np.zeros(f, dtype=bool)
        self._gap_state = np.zeros(1 + f, dtype=int)

    def _space_time_stage(self, arena: Arena) -> people.LeaderSpaceTime:
        """The leader's space-time plan among the people (every obstacle of class ``human``; the others and the
        arena's walls block its grid)."""
        table, field_ = self.table, self.field
        humans = np.flatnonzero(np.asarray(table.kinds) == "human")
        others = np.flatnonzero(np.asarray(table.kinds) != "human")

        def static_gap_m(points_m: np.ndarray) -> np.ndarray:
            if not others.size:
                return np.full(len(points_m), np.inf)
            return field_.query(points_m)[0][:, others].min(axis=1)

        cfg = self.config
        planner = SpaceTimePlanner(
            (arena.width_m, arena.height_m),
            static_gap_m,
            self.route.goal_m,
            cfg.apf.goal_tolerance_m,
        )
        return people.LeaderSpaceTime(
            planner,
            self.tracks,
            humans,
            table.radius_m,
            self._slot_offsets_m,
            cfg.drone.radius_m,
            cfg.apf.max_speed_m_s,
        )

    def _slot_offsets_m(self) -> np.ndarray:
        """(F, 2) the followers' slots about the leader now (formation radius and angles in use)."""
        a = self.lane_slots.angles_rad
        return self.separation.value_m * np.stack([np.cos(a), np.sin(a)], axis=1)

    def replace_path(self, path_m: np.ndarray) -> None:
        """Fly ``path_m`` ((M, 2) metres, from near the leader to the same goal) from the next step on.

        The formation, impedance and people state carry on; the leader tracks the new path's waypoints from
        its first.
        """
        self.route.replace(path_m)

    @property
    def goal_m(self) -> np.ndarray:
        return self.route.goal_m

    @property
    def slot_angles_rad(self) -> np.ndarray:
        """(F,) formation angles in use: the scenario's, or near the goal an orientation clear of the lanes of
        the people walking there (:mod:`~impedance_diffusion.control.people.lane_slots`)."""
        return self.lane_slots.angles_rad.copy()

    def initial_separation_m(self, leader_xy_m: np.ndarray) -> float:
        """Formation radius of the class nearest to ``leader_xy_m`` (the radius used at the first step), at
        least :attr:`min_radius_m`."""
        dist, _ = self.field.query(np.asarray(leader_xy_m, float).reshape(1, 2))
        if dist.shape[1] == 0:
            return max(float(self.table.default.separation_distance_m), self.min_radius_m)
        return max(float(self.table.separation_m[int(np.argmin(dist[0]))]), self.min_radius_m)

    def reset(self, state: SwarmState) -> None:
        """Clear all state before a flight; the formation radius starts at the nearest class's value."""
        self.route.tracker.reset()
        self.formation.reset()
        self.hysteresis.reset()
        self.obstacle_impedance.reset()
        self.deflection.reset()
        if self.escape is not None:
            self.escape.reset()
        if self.slot_assignment is not None:
            self.slot_assignment.reset()
        if self.space_time is not None:
            self.space_time.reset()
        self.separation.value_m = self.initial_separation_m(state.pos_m[0, :2])
        self.leader.reset(state.pos_m[0, :2])
        self.view.reset()
        if self.people is not None:
            self.people.reset()
        self._yielding[:] = False
        self._escaping[:] = False
        self._gap_state[:] = FREE
        self.lane_slots.reset()
        self.shaper.reset(state.pos_m)

    def walkers_ahead_m(
        self, centres_m: np.ndarray, horizon_s: float, step_s: float = 0.1
    ) -> np.ndarray | None:
        """(T, O, 2) where the obstacles walking now are predicted at ``step_s, 2 step_s, ... horizon_s`` from
        ``centres_m`` ((O, 2) metres: as the people layer predicts them, reflected at the remembered ends of
        their walk); an obstacle not walking stays where it is. None: no horizon, or nobody walks."""
        walking = self.tracks.walking
        if horizon_s <= 0.0 or not walking.any():
            return None
        centres = np.asarray(centres_m, float).reshape(-1, 2)
        times = np.arange(1, int(np.ceil(horizon_s / step_s - 1e-9)) + 1) * step_s
        ahead = self.tracks.predict_m(centres, self.tracks.velocity_m_s, times)
        return np.where(walking[None, :, None], ahead, centres[None])

    def _lane_distance(self, t_s: float):
        """Map of (S, 2) points to their (S,) surface distance from the nearest walker's lane known at ``t_s``
        (None: people handling is off or no lane is known)."""
        if self.people is None:
            return None
        known = self.tracks.known(t_s)
        if not known.any():
            return None
        radius = self.table.radius_m[known]
        return lambda xy: self.tracks.lane_distance_m(xy, known, radius).min(axis=1)

    def step(
        self,
        state: SwarmState,
        obstacle_xy_m: np.ndarray | None = None,
        obstacle_vel_m_s: np.ndarray | None = None,
    ) -> ControlOutput:
        """Setpoints for the measured ``state``.

        Args:
            state: the measured drones.
            obstacle_xy_m: (O, 2) obstacle centres (the time-0 ones if None).
            obstacle_vel_m_s: (O, 2) their velocities where the source tracks them (None: the controller's
                tracks differentiate the centres).
        """
        centres = self.field.base_xy_m if obstacle_xy_m is None else np.asarray(obstacle_xy_m, float)
        apf_point = self.leader.apf_point()
        view = self.view.build(state, centres, apf_point, self.route.goal_m, obstacle_vel_m_s)
        leader = run_chain(self.leader_stages, view, lead.LeaderStep())
        leader_sp = np.array([leader.setpoint_xy_m[0], leader.setpoint_xy_m[1], self.altitude_m])
        start = follow.FollowerStep(
            leader_setpoint_m=leader_sp,
            yielding=self._yielding[1:].copy(),
            lag_lead_m=self.leader.velocity_m_s[:2] * self.config.drone.tracking_lag_s,
        )
        followers = run_chain(self.follower_stages, view, start)
        yielding = np.concatenate([[leader.yielding], followers.yielding])
        events = self._events(yielding)
        self._yielding = yielding
        targets = followers.targets_m.copy()
        targets[:, :2] = followers.xy_m
        targets[:, 2] = self.altitude_m
        shaped = self.config.shaping.enabled and self.config.shaping.feed_forward
        return ControlOutput(
            setpoints_m=np.vstack([leader_sp[None, :], targets]),
            velocity_cmd_m_s=self.leader.velocity_m_s.copy(),
            leader_velocity_m_s=view.leader_velocity_m_s.copy(),
            waypoint_index=self.route.index,
            waypoint_m=leader.waypoint_m.copy(),
            active_obstacle=view.active.index,
            active_class=view.active.kind,
            separation_m=followers.separation_m,
            human_mode=followers.human_mode,
            deflection_m=followers.slot_offset_m,
            pair_deflection_m=followers.pair_deflection_m,
            goal_reached=view.goal_reached,
            yielding=self._yielding.copy(),
            deflection_radius_m=self.table.deflection_m.copy(),
            setpoint_velocity_m_s=feed_forward_3d(self.shaper.velocity_m_s) if shaped else None,
            setpoint_accel_m_s2=feed_forward_3d(self.shaper.accel_m_s2) if shaped else None,
            events=events,
        )

    def _events(self, yielding: np.ndarray) -> tuple[ControlEvent, ...]:
        """This step's events: the yields, escapes and lane waits and crossings that began or ended."""
        events = transitions("yield", self._yielding, yielding)
        if self.escape is not None:
            events += transitions("escape", self._escaping, self.escape.escaping, first=1)
            self._escaping = self.escape.escaping.copy()
        if self.people is not None:
            state = self.people.gaps.state
            events += transitions("lane_wait", self._gap_state == WAIT, state == WAIT)
            events += transitions("lane_crossing", self._gap_state == CROSS, state == CROSS)
            self._gap_state = state.copy()
        return tuple(sorted(events, key=lambda e: e.drone))
