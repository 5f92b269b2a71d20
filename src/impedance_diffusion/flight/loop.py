"""Fly one scenario along a global path: the closed loop backend -> safety -> controller -> backend.

:func:`fly` builds the swarm controller for the scenario and parameters, runs it on a backend (the embedded
simulator by default) at the control rate until the whole swarm has arrived, a safety stop, a collision or the
time limit, then lands. The swarm has arrived when the leader is within the goal tolerance and every follower
within ``slot_tolerance_m`` of its formation slot around the leader (``x_L + R (cos theta_j, sin theta_j)``,
moved by the drone--obstacle impedance where it lies inside an obstacle's deflection radius);
after the leader's arrival the followers get ``settle_time_s`` to take their slots. ``metrics.json`` names
every drone that did not arrive and why (:func:`~impedance_diffusion.flight.metrics.drone_outcomes`).
With ``out_dir`` it writes ``trajectory.csv`` (one row per control step: time, every drone's
x, y, z, vx, vy, vz, every obstacle's x, y), ``metrics.json``, ``top_view.png``, ``time_series.png`` and
``flight.gif``.

Failure reasons: ``"timeout"`` (the leader did not reach the goal in ``max_time_s``), ``"follower_stalled"``
(a follower stood still away from its slot), ``"formation_timeout"`` (followers still on their way when the
settle time or the time limit ran out), ``"collision"``, and the safety stops ``"geofence"``,
``"geofence_ceiling"``, ``"geofence_floor"``, ``"non_finite"``, ``"stale_poses"``
(:data:`~impedance_diffusion.backends.base.SAFETY_STOP_REASONS`).
"""

from __future__ import annotations

import io
import logging
import math
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from impedance_diffusion.atomic_io import write_json_atomic, write_text_atomic
from impedance_diffusion.backends.base import (
    Backend,
    CollisionEvent,
    CollisionReporter,
    GroundTruthSource,
    SafetyConfig,
    SafetyLayer,
    SafetyStopError,
    safe_flight,
)
from impedance_diffusion.control.controller import (
    DEFAULT_CLASS,
    HARD_CLASS,
    ControllerConfig,
    SwarmController,
)
from impedance_diffusion.control.obstacles import ObstacleTable
from impedance_diffusion.control.parameter_source import ParameterSource
from impedance_diffusion.control.state import ControlOutput
from impedance_diffusion.errors import ImpedanceDiffusionError, field_error
from impedance_diffusion.flight.metrics import FlightLog, compute_flight_metrics, slot_errors_m
from impedance_diffusion.flight.replan import (
    BlockageMonitor,
    ReplanConfig,
    ReplanEvent,
    Replanner,
    snapshot_world,
)
from impedance_diffusion.sim.simulator import SimulatedBackend, SimulatorConfig
from impedance_diffusion.swarm_state import SwarmState
from impedance_diffusion.validation import (
    check_bool,
    check_int,
    check_range,
    set_checked,
)
from impedance_diffusion.world.obstacle_field import ObstacleField
from impedance_diffusion.world.polyline import as_polyline
from impedance_diffusion.world.scenario import Obstacle, Scenario
from impedance_diffusion.world.scenario_io import check_start_spots, follower_start_spots_m

logger = logging.getLogger(__name__)

MAX_FLIGHT_TIME_S = 3600.0
"""Longest flight time limit accepted (s)."""
MAX_FLIGHT_STEPS = 360_000
"""Most control steps of one flight (max_time_s x control rate): the flight log is allocated for all of them."""
MAX_START_JITTER_M = 10.0
"""Largest start jitter accepted (m)."""


@dataclass(frozen=True)
class FlightConfig:
    """Settings of one flight.

    Attributes:
        controller: swarm controller.
        simulator: embedded simulator (used when no backend is given).
        safety: geofence and watchdog.
        replan: when the path is re-planned around a blocking person (with a ``replanner`` given to :func:`fly`).
        max_time_s: a flight that has not reached the goal by then fails with ``"timeout"``.
        start_jitter_m: standard deviation of a random offset of the start position (per axis, horizontal).
        stop_on_collision: end the flight at the first contact (``"collision"``).
        write_plots: write the top view and the time series when an output folder is given.
        write_animation: write the GIF when an output folder is given.
        animation_max_frames: frames of the GIF at most (the flight is subsampled evenly).
        animation_fps: GIF frame rate.
        require_formation: success needs every follower in its slot (False: the leader at the goal is enough,
            the flight ends there).
        slot_tolerance_m: a follower is in its slot within this distance of it.
        settle_time_s: after the leader reached the goal, the followers have this long to take their slots.
        stall_speed_m_s, stall_time_s: a follower away from its slot that stayed slower than
            ``stall_speed_m_s`` for the last ``stall_time_s`` of the flight has stalled.
    """

    controller: ControllerConfig = field(default_factory=ControllerConfig)
    simulator: SimulatorConfig = field(default_factory=SimulatorConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    replan: ReplanConfig = field(default_factory=ReplanConfig)
    max_time_s: float = 60.0
    start_jitter_m: float = 0.0
    stop_on_collision: bool = True
    write_plots: bool = True
    write_animation: bool = True
    animation_max_frames: int = 60
    animation_fps: int = 12
    require_formation: bool = True
    slot_tolerance_m: float = 0.15
    settle_time_s: float = 15.0
    stall_speed_m_s: float = 0.05
    stall_time_s: float = 1.5

    def __post_init__(self) -> None:
        for name, kind in (
            ("controller", ControllerConfig),
            ("simulator", SimulatorConfig),
            ("safety", SafetyConfig),
            ("replan", ReplanConfig),
        ):
            if not isinstance(getattr(self, name), kind):
                raise field_error("FlightConfig", name, getattr(self, name), f"must be a {kind.__name__}")
        max_time_s = check_range(
            "FlightConfig", "max_time_s", self.max_time_s, 0.0, MAX_FLIGHT_TIME_S, low_open=True
        )
        set_checked(self, "max_time_s", max_time_s)
        steps = max_time_s * self.controller.control_rate_hz
        if steps > MAX_FLIGHT_STEPS:
            raise field_error(
                "FlightConfig",
                "max_time_s",
                max_time_s,
                f"x control rate {self.controller.control_rate_hz} Hz is over {MAX_FLIGHT_STEPS} control steps",
            )
        set_checked(
            self,
            "start_jitter_m",
            check_range("FlightConfig", "start_jitter_m", self.start_jitter_m, 0.0, MAX_START_JITTER_M),
        )
        for name in ("slot_tolerance_m", "settle_time_s", "stall_speed_m_s", "stall_time_s"):
            limit = MAX_FLIGHT_TIME_S if name.endswith("_s") else 10.0
            set_checked(
                self,
                name,
                check_range("FlightConfig", name, getattr(self, name), 0.0, limit, low_open=True),
            )
        for name in ("stop_on_collision", "write_plots", "write_animation", "require_formation"):
            check_bool("FlightConfig", name, getattr(self, name))
        check_int("FlightConfig", "animation_max_frames", self.animation_max_frames, 2, 1000)
        check_int("FlightConfig", "animation_fps", self.animation_fps, 1, 60)

    def with_shaped_setpoints(self) -> FlightConfig:
        """These settings with setpoint shaping on (``ControllerConfig.shaping.enabled``)."""
        controller = self.controller
        shaping = replace(controller.shaping, enabled=True)
        return replace(self, controller=replace(controller, shaping=shaping))

    def with_people_plan(self, on: bool = True) -> FlightConfig:
        """These settings with the leader's space-time plan among people on or off (``PeopleConfig.space_time``)."""
        controller = self.controller
        people = replace(controller.people, space_time=bool(on))
        return replace(self, controller=replace(controller, people=people))


@dataclass(frozen=True)
class FlightResult:
    """Outcome of :func:`fly`; ``metrics`` is what ``metrics.json`` holds, ``files`` maps role -> path."""

    success: bool
    failure_reason: str | None
    time_to_goal_s: float | None
    metrics: dict[str, object]
    log: FlightLog
    collisions: list[CollisionEvent]
    files: dict[str, Path]


def initial_positions_m(
    scenario: Scenario,
    leader_xy_m: np.ndarray,
    radius_m: float,
    drone_radius_m: float = 0.05,
    clearance_m: float = 0.15,
    spacing_m: float = 0.20,
    cell_m: float = 0.025,
) -> np.ndarray:
    """(N, 3) start positions: the leader at ``leader_xy_m``, the followers on their circle of ``radius_m``.

    A follower spot closer than ``clearance_m`` to an obstacle surface moves to the nearest point (on a grid of
    ``cell_m``) that is that clear of every obstacle, inside the arena and ``spacing_m`` from every drone
    placed before it (logged). Nothing else is moved: a spot outside the arena or too close to another drone's
    raises :class:`~impedance_diffusion.errors.ConfigError` naming the follower
    (:func:`~impedance_diffusion.world.scenario_io.check_start_spots`).
    """
    xy = follower_start_spots_m(scenario, radius_m, np.asarray(leader_xy_m, float)[:2])
    field_ = ObstacleField(scenario.obstacles)
    blocked = np.zeros(len(xy), bool)
    if field_.num_obstacles and len(xy) > 1:
        blocked[1:] = field_.query(xy[1:])[0].min(axis=1) < clearance_m
    if blocked.any():
        arena = scenario.arena
        gx = np.arange(drone_radius_m, arena.width_m - drone_radius_m + 1e-9, cell_m)
        gy = np.arange(drone_radius_m, arena.height_m - drone_radius_m + 1e-9, cell_m)
        grid = np.stack(np.meshgrid(gx, gy), axis=-1).reshape(-1, 2)
        grid = grid[field_.query(grid)[0].min(axis=1) >= clearance_m]
        for j in np.flatnonzero(blocked):
            placed = xy[~blocked]  # the leader, the unmoved followers and those moved already
            free = grid[
                (np.hypot(*(grid[:, None, :] - placed[None]).transpose(2, 0, 1)) >= spacing_m).all(axis=1)
            ]
            if free.size == 0:
                break  # the check below names the follower
            new = free[int(np.argmin(np.hypot(*(free - xy[j]).T)))]
            logger.info(
                "follower %d: start spot inside an obstacle, moved %.3f m", j, float(np.hypot(*(new - xy[j])))
            )
            xy[j], blocked[j] = new, False
    check_start_spots(scenario, xy, scenario.name, drone_radius_m=drone_radius_m)
    return np.hstack([xy, np.full((len(xy), 1), scenario.arena.altitude_m)])


def _mission_path(plan_path_m: np.ndarray, scenario: Scenario, tolerance_m: float) -> np.ndarray:
    path = as_polyline(plan_path_m, "plan_path_m", min_points=1)
    goal = np.asarray(scenario.goal_m, float)
    if np.hypot(*(path[-1] - goal)) > tolerance_m:
        logger.info(
            "the plan ends %.3f m from the goal: the goal is appended", float(np.hypot(*(path[-1] - goal)))
        )
        path = np.vstack([path, goal[None]])
    return path


class _FlightRecorder:
    """Per-step arrays, preallocated for ``steps`` rows and named as the :class:`FlightLog` fields they become."""

    def __init__(self, steps: int, num_drones: int, num_obstacles: int) -> None:
        n, f, o = num_drones, num_drones - 1, num_obstacles
        self.arrays: dict[str, np.ndarray] = {
            "t_s": np.zeros(steps),
            "pos_m": np.zeros((steps, n, 3)),
            "vel_m_s": np.zeros((steps, n, 3)),
            "measured_pos_m": np.zeros((steps, n, 3)),
            "setpoints_m": np.zeros((steps, n, 3)),
            "obstacle_xy_m": np.zeros((steps, o, 2)),
            "human_mode": np.zeros((steps, f), bool),
            "deflection_m": np.zeros((steps, f, 2)),
            "pair_deflection_m": np.zeros((steps, f, o)),
            "separation_m": np.zeros(steps),
            "active_obstacle": np.full(steps, -1, int),
            "waypoint_index": np.zeros(steps, int),
            "stale": np.zeros(steps, bool),
        }
        self.num_rows = 0

    def add(
        self,
        *,
        t_s: float,
        truth: SwarmState,
        measured: SwarmState,
        setpoints_m: np.ndarray,
        obstacle_xy_m: np.ndarray,
        output: ControlOutput | None,
        stale: bool,
    ) -> None:
        """Record one control step; ``output`` is the controller's latest (None before its first step)."""
        row: dict[str, object] = {
            "t_s": t_s,
            "pos_m": truth.pos_m,
            "vel_m_s": truth.vel_m_s,
            "measured_pos_m": measured.pos_m,
            "setpoints_m": setpoints_m,
            "obstacle_xy_m": obstacle_xy_m,
            "stale": stale,
        }
        if output is not None:
            row.update(
                human_mode=output.human_mode,
                deflection_m=output.deflection_m,
                pair_deflection_m=output.pair_deflection_m,
                separation_m=output.separation_m,
                active_obstacle=output.active_obstacle,
                waypoint_index=output.waypoint_index,
            )
        for name, value in row.items():
            self.arrays[name][self.num_rows] = value
        self.num_rows += 1

    def freeze(self, angles_rad: np.ndarray, field_: ObstacleField) -> FlightLog:
        """The recorded rows as a :class:`FlightLog`."""
        return FlightLog(
            **{name: values[: self.num_rows] for name, values in self.arrays.items()},
            angles_rad=angles_rad,
            obstacle_names=tuple(o.name for o in field_.obstacles),
            obstacle_kinds=field_.kinds,
        )


class _PerceivedToTruth:
    """Maps the controller's per-obstacle outputs (perceived obstacles) onto the true obstacles for the log.

    Each true obstacle takes the perceived obstacle nearest to it at time 0 (surface distance of the perceived
    footprint to the true centre, within ``max_distance_m``); each perceived obstacle the true one nearest to
    its centre.
    """

    def __init__(self, perceived: ObstacleField, truth: ObstacleField, max_distance_m: float = 0.5) -> None:
        self.truth = truth
        self.columns = np.full(truth.num_obstacles, -1, dtype=int)
        self.owner = np.full(perceived.num_obstacles + 1, -1, dtype=int)  # last entry: no active obstacle
        if perceived.num_obstacles and truth.num_obstacles:
            dist, _ = perceived.query(truth.base_xy_m)  # (O_true, O_perceived)
            best = np.argmin(dist, axis=1)
            ok = dist[np.arange(truth.num_obstacles), best] <= max_distance_m
            self.columns[ok] = best[ok]
            back, _ = truth.query(perceived.base_xy_m)  # (O_perceived, O_true)
            nearest = np.argmin(back, axis=1)
            near = back[np.arange(perceived.num_obstacles), nearest] <= max_distance_m
            self.owner[:-1] = np.where(near, nearest, -1)

    def output(self, out: ControlOutput) -> ControlOutput:
        pair = np.asarray(out.pair_deflection_m)
        mapped = np.zeros(pair.shape[:-1] + (self.truth.num_obstacles,))
        has = self.columns >= 0
        mapped[..., has] = pair[..., self.columns[has]]
        return replace(
            out, pair_deflection_m=mapped, active_obstacle=int(self.owner[int(out.active_obstacle)])
        )

    def deflection_radius_m(self, perceived_d_def: np.ndarray, parameters: ParameterSource) -> np.ndarray:
        """(O_true,) each true obstacle's ``d_def``: its perceived obstacle's, else its class's."""
        d_def = np.asarray(perceived_d_def, float).reshape(-1)
        return np.array(
            [
                d_def[k] if k >= 0 else parameters.for_class(kind).obstacle_deflection_m
                for k, kind in zip(self.columns, self.truth.kinds, strict=True)
            ],
            dtype=float,
        )


def fly(
    scenario: Scenario,
    plan_path_m: np.ndarray,
    parameters: ParameterSource,
    config: FlightConfig | None = None,
    out_dir: str | Path | None = None,
    rng: np.random.Generator | None = None,
    backend: Backend | None = None,
    perceived_obstacles: Sequence[Obstacle] | None = None,
    perceived_positions: Callable[[float], np.ndarray] | None = None,
    replanner: Replanner | None = None,
    perceived_velocities: Callable[[float], np.ndarray] | None = None,
) -> FlightResult:
    """Fly ``scenario`` along ``plan_path_m`` and return the outcome, metrics and log.

    Args:
        scenario: arena, obstacles, start, goal and swarm.
        plan_path_m: (M, 2) global path in metres; the scenario's goal is appended if the path stops short of
            it.
        parameters: per-class impedance parameters (e.g. a ``ParameterTable``).
        config: flight settings (defaults when None).
        out_dir: folder for trajectory.csv, metrics.json, plots and animation; nothing is written when None.
        rng: generator for the start jitter and the simulator's noise; ``default_rng(0)`` when None.
        backend: backend to fly on; the embedded simulator when None.
        perceived_obstacles: the controller's world (e.g. ``semantics.world.PerceivedWorld.obstacles``): the APF
            and both impedance laws read these obstacles, at the positions of their own motion (if any),
            while the simulator, the contacts and the metrics keep the scenario's true obstacles. ``parameters``
            is then keyed by these obstacles' names. None: the controller reads the scenario's obstacles and
            the backend's obstacle positions.
        perceived_positions: with ``perceived_obstacles``, a pose stream ``t_s -> (O, 2)`` of their centres
            (e.g. ``semantics.tracker.PerceivedPoseStream``, humans tracked in camera frames); None: their own
            motion.
        replanner: plans a new path from the leader to the goal on a snapshot of the controller's world when
            a person blocks the way (:mod:`~impedance_diffusion.flight.replan`); None: the path is never
            re-planned. ``metrics["replans"]`` counts the re-plans, ``metrics["replan_events"]`` lists them.
        perceived_velocities: with ``perceived_positions``, ``t_s -> (O, 2)`` velocities of the same centres
            as their tracker estimates them (e.g. ``PerceivedPoseStream.velocities_m_s``): the controller uses
            them as they are instead of differentiating the centres again; None: it differentiates them.

    Raises:
        KeyboardInterrupt: Ctrl-C, SIGTERM or SIGHUP during the flight: the swarm is landed and, when a step was
            flown, the flight's files are written first (``failure_reason`` and ``interrupted``: ``"interrupted"``,
            true), then the interrupt is raised again.
    """
    config = config or FlightConfig()
    rng = rng if rng is not None else np.random.default_rng(0)
    ccfg = config.controller
    field_ = ObstacleField(scenario.obstacles)
    control_field = field_ if perceived_obstacles is None else ObstacleField(tuple(perceived_obstacles))
    angles = scenario.swarm.angles_rad()
    path = _mission_path(plan_path_m, scenario, ccfg.apf.goal_tolerance_m)
    controller = SwarmController(
        control_field, path, parameters, angles, scenario.arena.altitude_m, ccfg, scenario.arena
    )
    n = 1 + angles.size
    if backend is None:
        backend = SimulatedBackend(scenario, n, config.simulator, rng)
    if backend.num_drones != n:
        raise field_error(
            "fly", "backend.num_drones", backend.num_drones, f"the scenario's swarm has {n} drones"
        )
    start = np.asarray(scenario.start_m, float)
    if config.start_jitter_m > 0:
        start = start + rng.normal(0.0, config.start_jitter_m, 2)
    spawn = scenario.swarm.spawn_radius_m
    radius = spawn if spawn is not None else controller.initial_separation_m(start)
    initial = initial_positions_m(scenario, start, radius, config.simulator.drone_radius_m)
    safety = SafetyLayer(scenario.arena, config.safety)
    dt = ccfg.dt_s
    steps = int(math.ceil(config.max_time_s / dt)) + 1
    recorder = _FlightRecorder(steps, n, field_.num_obstacles)
    to_truth = None if control_field is field_ else _PerceivedToTruth(control_field, field_)
    failure: str | None = "timeout"
    time_to_goal: float | None = None
    leader_arrival: float | None = None
    collisions: list[CollisionEvent] = []
    replans: list[ReplanEvent] = []
    yields = _YieldCounter(ccfg.dt_s)
    table = ObstacleTable.build(parameters, control_field, DEFAULT_CLASS, HARD_CLASS)
    monitor = None
    if replanner is not None and config.replan.enabled:
        monitor = BlockageMonitor(
            control_field.obstacles,
            table.soft,
            np.asarray(scenario.goal_m),
            ccfg.apf.goal_tolerance_m,
            config.replan,
        )
    reporter = backend if isinstance(backend, CollisionReporter) else None
    truth_source = backend if isinstance(backend, GroundTruthSource) else None
    interrupt: KeyboardInterrupt | None = None
    try:
        with safe_flight(backend):
            backend.reset(initial)
            controller.reset(backend.read_poses())
            out: ControlOutput | None = None
            for _ in range(steps):
                reading, now = backend.read_poses(), backend.now_s()
                try:
                    status = safety.check(reading, now)
                except SafetyStopError as stop:
                    logger.warning("safety stop: %s", stop)
                    failure = stop.reason
                    break
                obstacles = backend.read_obstacle_positions()
                if obstacles is None:
                    obstacles = field_.centres_at(now)
                if status == "fresh":
                    seen_vel = None
                    if to_truth is None:
                        seen = obstacles
                    elif perceived_positions is not None:
                        seen = np.asarray(perceived_positions(float(now)), float).reshape(-1, 2)
                        if perceived_velocities is not None:
                            seen_vel = np.asarray(perceived_velocities(float(now)), float).reshape(-1, 2)
                    else:
                        seen = control_field.centres_at(now)
                    out = controller.step(reading, seen, seen_vel)
                    yields.update(out)
                    setpoints = out.setpoints_m
                    if monitor is not None:
                        blocker = monitor.update(now, reading.pos_m[0, :2], seen)
                        if blocker is not None:
                            replans.append(
                                _replan(
                                    controller,
                                    control_field,
                                    replanner,
                                    scenario,
                                    now,
                                    reading,
                                    seen,
                                    table.soft,
                                    blocker,
                                    config,
                                )
                            )
                else:
                    setpoints = reading.pos_m
                try:
                    sent = safety.filter(setpoints, status)
                except SafetyStopError as stop:  # a non-finite setpoint: nothing is sent
                    logger.warning("safety stop: %s", stop)
                    failure = stop.reason
                    break
                velocity, accel = _feed_forward(out if status == "fresh" else None, setpoints, sent)
                backend.send_setpoints(sent, velocity_m_s=velocity, accel_m_s2=accel)
                truth = truth_source.true_poses() if truth_source is not None else reading
                recorder.add(
                    t_s=now,
                    truth=truth,
                    measured=reading,
                    setpoints_m=sent,
                    obstacle_xy_m=obstacles,
                    output=out if to_truth is None or out is None else to_truth.output(out),
                    stale=status != "fresh",
                )
                if reporter is not None:
                    collisions = reporter.collisions()
                if collisions and config.stop_on_collision:
                    failure = "collision"
                    break
                if out is not None and status == "fresh":
                    if out.goal_reached and leader_arrival is None:
                        leader_arrival = float(now)
                    if out.goal_reached and (
                        not config.require_formation
                        or (
                            slot_errors_m(reading.pos_m, angles, out.separation_m, out.deflection_m)
                            <= config.slot_tolerance_m
                        ).all()
                    ):
                        failure, time_to_goal = None, float(now)
                        break
                    if leader_arrival is not None and now - leader_arrival >= config.settle_time_s:
                        failure = "formation_timeout"
                        break
                backend.advance(dt)
            if reporter is not None:
                collisions = reporter.collisions()
            backend.land()
    except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM, SIGHUP: landed by safe_flight; keep what was flown
        if recorder.num_rows < 2:  # nothing flown yet: no flight record
            raise
        interrupt, failure, time_to_goal = exc, "interrupted", None
        logger.warning("flight interrupted: writing the partial record (%d steps)", recorder.num_rows)
    log = recorder.freeze(angles, field_)
    if failure is None and collisions:
        failure, time_to_goal = "collision", None  # arrived, but not without contact
    if failure == "timeout" and leader_arrival is not None:
        failure = "formation_timeout"
    outcome = dict(
        slot_tolerance_m=config.slot_tolerance_m if config.require_formation else math.inf,
        goal_tolerance_m=ccfg.apf.goal_tolerance_m,
        stall_speed_m_s=config.stall_speed_m_s,
        stall_time_s=config.stall_time_s,
        leader_time_to_goal_s=leader_arrival,
        goal_zone_m=ccfg.people.lane_slots.trigger_distance_m,
    )
    success = failure is None
    d_def = out.deflection_radius_m if out is not None else table.deflection_m  # None: no step was flown
    metrics = compute_flight_metrics(
        log,
        field_,
        d_def if to_truth is None else to_truth.deflection_radius_m(d_def, parameters),
        config.simulator.drone_radius_m,
        success=success,
        failure_reason=failure,
        time_to_goal_s=time_to_goal,
        collisions=collisions,
        goal_m=np.asarray(scenario.goal_m),
        **outcome,
    )
    if failure == "formation_timeout" and any(d["reason"] == "stalled" for d in metrics["failed_drones"]):
        failure = metrics["failure_reason"] = "follower_stalled"
    metrics["scenario"] = scenario.name
    metrics["yields"], metrics["yield_time_s"] = yields.onsets, yields.drone_time_s
    metrics["replans"] = len(replans)
    metrics["replan_events"] = [event.to_dict() for event in replans]
    if interrupt is not None:
        metrics["interrupted"] = True
    files: dict[str, Path] = {}
    if out_dir is not None:
        files = write_flight_outputs(Path(out_dir), scenario, path, log, metrics, config)
    if interrupt is not None:
        raise interrupt
    logger.info("flight %s: %s in %.2f s", scenario.name, "success" if success else failure, log.t_s[-1])
    return FlightResult(success, failure, time_to_goal, metrics, log, collisions, files)


class _YieldCounter:
    """How often the drones began to yield to a person (the output's ``yield_started`` events, summed over the
    N drones) and for how long (drone-seconds, from its per-step (N,) yield flags)."""

    def __init__(self, dt_s: float) -> None:
        self.dt_s = dt_s
        self.onsets = 0
        self.drone_time_s = 0.0

    def update(self, out: ControlOutput) -> None:
        self.onsets += sum(1 for e in out.events if e.kind == "yield_started")
        self.drone_time_s += float(np.count_nonzero(out.yielding)) * self.dt_s


def _replan(
    controller: SwarmController,
    control_field: ObstacleField,
    replanner: Replanner,
    scenario: Scenario,
    t_s: float,
    reading: SwarmState,
    centres_m: np.ndarray,
    people: np.ndarray,
    blocker: str,
    config: FlightConfig,
) -> ReplanEvent:
    """Plan from the leader to the goal on the world as seen now (``people``: (O,) bool, the obstacle table's
    ``soft`` column; the walkers also where they are predicted, and where that leaves no way, only where they
    are) and hand the path to the controller."""
    leader = reading.pos_m[0, :2]
    ahead = controller.walkers_ahead_m(centres_m, config.replan.walker_ahead_s)
    margin = config.replan.person_margin_m

    def plan_on(ahead_m: np.ndarray | None) -> np.ndarray:
        world = snapshot_world(scenario, control_field.obstacles, people, centres_m, leader, margin, ahead_m)
        return np.asarray(replanner(world, leader, np.asarray(scenario.goal_m, float)), float)

    started = time.perf_counter()
    try:
        try:
            path = plan_on(ahead)
        except ImpedanceDiffusionError:
            if ahead is None:
                raise
            path = plan_on(None)
    except ImpedanceDiffusionError as exc:
        ms = (time.perf_counter() - started) * 1e3
        logger.info("t = %.2f s: blocked by %s, no new path (%s)", t_s, blocker, exc)
        event = ReplanEvent(t_s, (float(leader[0]), float(leader[1])), blocker, False, 0, ms, str(exc))
    else:
        ms = (time.perf_counter() - started) * 1e3
        controller.replace_path(_mission_path(path, scenario, config.controller.apf.goal_tolerance_m))
        logger.info(
            "t = %.2f s: blocked by %s, re-planned (%d waypoints, %.1f ms)", t_s, blocker, len(path), ms
        )
        event = ReplanEvent(t_s, (float(leader[0]), float(leader[1])), blocker, True, len(path), ms)
    return event


def _feed_forward(
    out: ControlOutput | None, setpoints_m: np.ndarray, sent_m: np.ndarray
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The (N, 3) velocity and acceleration feed-forward sent with ``sent_m``: the shaped setpoints' where
    the safety layer sent them as they were, zero for a drone whose setpoint it clipped (None: no control
    output this step, or it has none)."""
    if out is None or out.setpoint_velocity_m_s is None or out.setpoint_accel_m_s2 is None:
        return None, None
    kept = np.all(np.asarray(setpoints_m) == sent_m, axis=1)[:, None]
    return np.where(kept, out.setpoint_velocity_m_s, 0.0), np.where(kept, out.setpoint_accel_m_s2, 0.0)


def _column_name(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_]+", "_", text)


def trajectory_csv(log: FlightLog) -> str:
    """The log as CSV text, one row per control step.

    Columns: ``t_s``; per drone ``drone{i}_{x,y,z}_m`` and ``drone{i}_{vx,vy,vz}_m_s`` (0 = leader); per
    obstacle ``{name}_{x,y}_m``.
    """
    n, o = log.pos_m.shape[1], log.obstacle_xy_m.shape[1]
    header = ["t_s"]
    cols = [log.t_s[:, None]]
    for i in range(n):
        header += [f"drone{i}_{a}_m" for a in "xyz"] + [f"drone{i}_v{a}_m_s" for a in "xyz"]
        cols += [log.pos_m[:, i], log.vel_m_s[:, i]]
    for j in range(o):
        name = _column_name(log.obstacle_names[j])
        header += [f"{name}_x_m", f"{name}_y_m"]
        cols.append(log.obstacle_xy_m[:, j])
    table = np.hstack(cols) if cols else np.zeros((0, 1))
    buffer = io.StringIO()
    np.savetxt(buffer, table, delimiter=",", fmt="%.5f", header=",".join(header), comments="")
    return buffer.getvalue()


def write_flight_outputs(
    out_dir: Path,
    scenario: Scenario,
    path_m: np.ndarray,
    log: FlightLog,
    metrics: dict[str, object],
    config: FlightConfig,
) -> dict[str, Path]:
    """Write trajectory.csv, metrics.json and (as configured) the plots and the GIF; return their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    files = {"trajectory": out_dir / "trajectory.csv", "metrics": out_dir / "metrics.json"}
    write_text_atomic(files["trajectory"], trajectory_csv(log))
    write_json_atomic(files["metrics"], metrics)
    if config.write_plots or config.write_animation:
        from impedance_diffusion.flight import plots as flight_plots

        if config.write_plots:
            files["top_view"] = flight_plots.plot_top_view(log, scenario, path_m, out_dir / "top_view.png")
            files["time_series"] = flight_plots.plot_time_series(log, scenario, out_dir / "time_series.png")
        if config.write_animation:
            files["animation"] = flight_plots.write_animation(
                log,
                scenario,
                path_m,
                out_dir / "flight.gif",
                config.animation_max_frames,
                config.animation_fps,
            )
    return files
