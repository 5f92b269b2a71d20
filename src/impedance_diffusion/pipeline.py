"""Image -> perceive -> retrieve -> plan -> fly: the main job, the one function the CLI and the demo call.

A mission starts from one image of the arena and the camera that took it (:mod:`impedance_diffusion.world.cameras`),
a start and a goal in metres on the floor. The image is rectified to the arena's orthographic top view
(:mod:`impedance_diffusion.world.rectify`); the scene reader reads that view and retrieval gives every obstacle
its impedance parameters (the VLM-RAG step); the global planner plans on the rectified view at its own input
size (diffusion) or on the obstacle geometry (the A* policy); the swarm flies the plan on a backend (the
embedded simulator by default).

The worlds of a mission:

- with ``semantics="perceive"`` (the default) the controller and the A* policy get the perceived world
  (:func:`~impedance_diffusion.semantics.world.perceive_world`: every obstacle's class, footprint and
  parameters); with a ``ground_truth`` scenario (``impdiff fly SCENARIO``, the demo, ``run --ground-truth``) the
  simulator keeps the true scenario for physics, contacts and metrics (``ground_truth: "scenario"`` in
  ``mission.json``), from an image alone the perceived world is also the simulated one (``"perceived"``);
- with ``semantics="table"`` the tracked obstacles of the ground truth (e.g. motion-capture names) are what the
  controller and the planner know, each with its true class's parameters.

The arena (floor extent ``[0, W] x [0, H]`` metres) is given explicitly, or taken from ``ground_truth``, or from
an orthographic camera's coverage. Every collaborator is typed by its protocol and may be injected; whatever is
not injected is built from :class:`MissionConfig`.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from impedance_diffusion.atomic_io import prepare_output_dir, write_json_atomic
from impedance_diffusion.errors import ConfigError, InputError, field_error
from impedance_diffusion.flight.loop import FlightConfig, FlightResult, fly
from impedance_diffusion.planning.base import Plan, Planner
from impedance_diffusion.planning.mission_points import check_points_clear, invalid_plan_hint
from impedance_diffusion.planning.scenario_planning import (
    PLANNER_NAMES,
    GeometryPlanner,
    make_planner,
    plan_on_scenario,
    planner_image_size_px,
    planner_view,
    replan_on_snapshot,
    scenario_camera,
)
from impedance_diffusion.planning.validity import (
    InvalidPlanError,
    ValidityConfig,
    occupancy_estimates,
    plan_with_occupancy,
)
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.semantics.change_mask import check_background
from impedance_diffusion.semantics.footprints import FOOTPRINT_SOURCES
from impedance_diffusion.sim.simulator import SimulatedBackend
from impedance_diffusion.validation import check_bool, check_choice, check_int, check_range
from impedance_diffusion.world.camera import Camera, OrthoTopCamera
from impedance_diffusion.world.cameras.resolution import MIN_GROUND_PX_PER_M, check_ground_resolution
from impedance_diffusion.world.palette import FLOOR_RGB
from impedance_diffusion.world.rectify import RectifiedView, check_camera_covers, rectify_to_topview
from impedance_diffusion.world.render import render_topview
from impedance_diffusion.world.scenario import Arena, Scenario, SwarmSettings

if TYPE_CHECKING:
    from impedance_diffusion.backends.base import Backend
    from impedance_diffusion.perception.base import SceneReader
    from impedance_diffusion.planning.diffusion.config import SamplerConfig
    from impedance_diffusion.retrieval.retriever import Retriever
    from impedance_diffusion.semantics.perceive import Perception
    from impedance_diffusion.semantics.tracker import PerceivedPoseStream, PerceivedWorldTracker
    from impedance_diffusion.semantics.world import PerceivedWorld, PerceptionConfig

logger = logging.getLogger(__name__)

#: Side of the square top view the scene reader is given, pixels (the embedded detector's training size).
DEFAULT_PERCEPTION_IMAGE_PX = 128
#: What an image planner may plan on (:attr:`MissionConfig.plan_on`).
PLAN_INPUTS = ("perceived", "image")
#: Side of the square top view written as ``scene.png``, pixels.
SCENE_IMAGE_PX = 512
#: Side of the orthographic ceiling image :func:`run_scenario_mission` renders of a scenario, pixels (more for
#: an arena this would show under 1.2 x the ground-resolution floor, up to :data:`SCENARIO_IMAGE_MAX_PX`).
SCENARIO_IMAGE_PX = 512
#: Largest side of that image, pixels (an arena too large to show sharply in it is refused, not rendered).
SCENARIO_IMAGE_MAX_PX = 2048
#: Resolution of the simulator's ceiling-camera video that tracks perceived humans, pixels per metre.
SIMULATED_VIDEO_PX_PER_M = 50.0
#: Largest side of a frame of that video, pixels (a larger arena gets fewer pixels per metre).
SIMULATED_VIDEO_MAX_SIDE_PX = 2048


@dataclass(frozen=True)
class MissionConfig:
    """Settings of one mission.

    Attributes:
        planner: ``"diffusion"`` (the shipped top-view planner) or ``"astar"`` (the A* policy).
        semantics: ``"perceive"`` (image -> reader -> retrieval -> association) or ``"table"`` (each obstacle's
            true class looked up in the database, e.g. from motion-capture names; needs a ground truth).
        reader: scene reader name for ``"perceive"`` (``default`` = the embedded detector).
        flight: flight settings.
        checkpoint: diffusion checkpoint folder; None = the shipped one. Diffusion only.
        sampler: diffusion sampler settings; None = the checkpoint's defaults. Diffusion only.
        perception_image_px: side of the square top view given to the scene reader, pixels.
        validity: the diffusion planner's validity settings (``fallback="astar"``); None = its defaults.
        allow_invalid: fly a plan the planner marked invalid (by default such a mission stops before flying).
        pose_stream_period_s: with ``"perceive"``, the time between two frames of the camera video that track
            the perceived humans during the flight, seconds.
        plan_on: what an image planner (the diffusion planner) plans on: ``"perceived"`` (the perceived world
            drawn in the look the planner was trained on: the camera's appearance never reaches it) or
            ``"image"`` (the rectified camera image itself). The A* policy plans on the perceived geometry
            either way.
        footprints: where perception takes obstacle footprints from without a background: ``"learned"``
            (the footprint segmenter) or ``"floor-colour"`` (a floor colour model fitted to the image);
            see :mod:`impedance_diffusion.semantics.world`.
    """

    planner: str = "diffusion"
    semantics: str = "perceive"
    reader: str = "default"
    flight: FlightConfig = FlightConfig()
    checkpoint: Path | None = None
    sampler: SamplerConfig | None = None
    perception_image_px: int = DEFAULT_PERCEPTION_IMAGE_PX
    validity: ValidityConfig | None = None
    allow_invalid: bool = False
    pose_stream_period_s: float = 0.25
    plan_on: str = "perceived"
    footprints: str = "learned"

    def __post_init__(self) -> None:
        src = "mission"
        check_choice(src, "footprints", self.footprints, FOOTPRINT_SOURCES)
        check_choice(src, "plan_on", self.plan_on, PLAN_INPUTS)
        check_choice(src, "planner", self.planner, PLANNER_NAMES)
        check_choice(src, "semantics", self.semantics, ("perceive", "table"))
        if not isinstance(self.flight, FlightConfig):
            raise field_error(src, "flight", self.flight, "must be a FlightConfig")
        if self.checkpoint is not None:
            if not isinstance(self.checkpoint, str | os.PathLike):
                raise field_error(src, "checkpoint", self.checkpoint, "must be a folder path or None")
            object.__setattr__(self, "checkpoint", Path(self.checkpoint))
        if self.sampler is not None:
            from impedance_diffusion.planning.diffusion.config import SamplerConfig

            if not isinstance(self.sampler, SamplerConfig):
                raise field_error(src, "sampler", self.sampler, "must be a SamplerConfig or None")
        if self.planner != "diffusion" and (self.checkpoint is not None or self.sampler is not None):
            raise field_error(
                src, "planner", self.planner, "checkpoint and sampler apply only to the diffusion planner"
            )
        check_int(src, "perception_image_px", self.perception_image_px, 8, 4096)
        check_bool(src, "allow_invalid", self.allow_invalid)
        check_range(src, "pose_stream_period_s", self.pose_stream_period_s, 0.01, 10.0)
        if self.validity is not None and not isinstance(self.validity, ValidityConfig):
            raise field_error(src, "validity", self.validity, "must be a ValidityConfig or None")


@dataclass(frozen=True)
class MissionResult:
    """Outcome of :func:`run_mission`.

    Attributes:
        plan: the global plan that was flown (``path_m`` (M, 2) metres, with the planner's metadata).
        perception: the perception as JSON, or None with ``semantics="table"``.
        flight: the flight's outcome, metrics and log.
        world: the scenario the swarm flew (the ground truth, or the perceived world).
        ground_truth: ``"scenario"`` (the simulator had the true scenario), ``"perceived"`` (the perceived world
            was also the simulated one) or ``"real"`` (a hardware backend flew the real arena).
        view: the top view the planner was given: the rectified image, or with ``plan_on="perceived"`` the
            perceived world drawn in its training look (None when the planner planned on geometry alone).
    """

    plan: Plan
    perception: dict | None
    flight: FlightResult
    world: Scenario | None = None
    ground_truth: str = "scenario"
    view: RectifiedView | None = None

    @property
    def plan_path_m(self) -> np.ndarray:
        """(M, 2) global path flown, metres."""
        return self.plan.path_m


def perceive_scenario(
    scenario: Scenario,
    reader: SceneReader | None = None,
    retriever: Retriever | None = None,
    image_px: int = DEFAULT_PERCEPTION_IMAGE_PX,
) -> Perception:
    """Render the scenario's top view, run the reader and the retrieval, associate to its obstacles.

    Args:
        scenario: the arena with its tracked obstacles.
        reader: scene reader; the embedded detector when None.
        retriever: parameter retriever; the packaged database when None.
        image_px: side of the square top view given to the reader, pixels.
    """
    camera = scenario_camera(scenario, image_px)
    return _perceive_view(render_topview(scenario, camera), camera, scenario, reader, retriever)


def _perceive_view(
    view: np.ndarray,
    camera: OrthoTopCamera,
    scenario: Scenario,
    reader: SceneReader | None,
    retriever: Retriever | None,
) -> Perception:
    """Read a top view and associate the retrieved classes to ``scenario``'s tracked obstacles."""
    from impedance_diffusion.retrieval.retriever import Retriever
    from impedance_diffusion.semantics.perceive import perceive

    if reader is None:
        from impedance_diffusion.perception.readers import make_reader

        reader = make_reader("default")
    return perceive(view, reader, retriever or Retriever(), camera.pixels_to_metres, scenario.obstacles)


def _check_point(name: str, point: Any, arena: Arena) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in point)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected two numbers (x_m, y_m)") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise InputError(f"{name} = {x:g},{y:g}: must be finite")
    if not arena.contains(np.array([[x, y]]))[0]:
        raise InputError(
            f"{name} = {x:g},{y:g} m: outside the {arena.width_m:g} x {arena.height_m:g} m arena"
        )
    return x, y


def check_mission_points(
    arena: Arena, start_m: Any, goal_m: Any
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Start and goal as ``(x_m, y_m)`` floats, checked: finite, inside ``arena``, not the same point.

    Raises:
        InputError: one line naming the bad point.
    """
    start, goal = _check_point("start", start_m, arena), _check_point("goal", goal_m, arena)
    if math.dist(start, goal) < 1e-6:
        raise InputError(f"goal = {goal[0]:g},{goal[1]:g} m: start and goal are the same point")
    return start, goal


def _mission_arena(arena: Arena | None, camera: Camera, ground_truth: Scenario | None) -> Arena:
    if arena is not None:
        if not isinstance(arena, Arena):
            raise field_error("run_mission", "arena", arena, "must be an Arena or None")
        return arena
    if ground_truth is not None:
        return ground_truth.arena
    if isinstance(camera, OrthoTopCamera) and camera.origin_m == (0.0, 0.0):
        return Arena(camera.arena_width_m, camera.arena_height_m)
    raise ConfigError(
        "run_mission: give the arena (floor extent) for a camera other than an orthographic one"
    )


def _perception_parts(
    config: MissionConfig, reader: SceneReader | None, retriever: Retriever | None
) -> tuple[SceneReader, Retriever, PerceptionConfig]:
    """The reader, retriever and perception settings of a ``semantics="perceive"`` mission, built once."""
    from impedance_diffusion.retrieval.retriever import Retriever
    from impedance_diffusion.semantics.world import PerceptionConfig

    if reader is None:
        from impedance_diffusion.perception.readers import make_reader

        reader = make_reader(config.reader)
    perception = PerceptionConfig(reader_image_px=config.perception_image_px, footprints=config.footprints)
    return reader, retriever or Retriever(), perception


def _perceive_world(
    image: np.ndarray,
    camera: Camera,
    arena: Arena,
    parts: tuple[SceneReader, Retriever, PerceptionConfig],
    tracker: PerceivedWorldTracker,
    background: np.ndarray | None = None,
) -> PerceivedWorld:
    """The perceived world of ``image`` at time 0 (every obstacle's class, footprint and parameters).

    Humans are named after their tracks in ``tracker`` (the names a pose stream then keeps up to date);
    ``background`` is the camera's view of the empty arena, or None.
    """
    from impedance_diffusion.semantics.world import perceive_world

    reader, retriever, perception = parts
    seen = perceive_world(image, camera, reader, retriever, arena, perception, background)
    perceived = tracker.update(seen, 0.0)
    logger.info(
        "perceived: %s",
        ", ".join(f"{o.name} at ({o.x_m:.2f}, {o.y_m:.2f})" for o in perceived.obstacles) or "no obstacles",
    )
    return perceived


def perceive_image_world(
    image: np.ndarray,
    camera: Camera,
    arena: Arena,
    config: MissionConfig | None = None,
    reader: SceneReader | None = None,
    retriever: Retriever | None = None,
    background: np.ndarray | None = None,
) -> PerceivedWorld:
    """The world :func:`run_mission` perceives in ``image`` before it plans (what `impdiff perceive` writes).

    Args:
        image: (H, W, 3) uint8 RGB of the arena, taken by ``camera``.
        camera: the camera that took it.
        arena: the floor extent the obstacles stand on.
        config: the mission settings (``reader``, ``perception_image_px``); None = the defaults.
        reader, retriever: as :func:`run_mission`'s (None = ``config.reader`` and the shipped database).
        background: as :func:`run_mission`'s.

    Returns:
        Every obstacle's class, footprint, height and parameters, humans named after their tracks.
    """
    from impedance_diffusion.semantics.tracker import PerceivedWorldTracker

    parts = _perception_parts(config or MissionConfig(), reader, retriever)
    if background is not None:
        check_background(background, image)
    return _perceive_world(image, camera, arena, parts, PerceivedWorldTracker(arena), background)


def simulated_ceiling_video(
    scenario: Scenario, px_per_m: float = SIMULATED_VIDEO_PX_PER_M
) -> tuple[Callable[[float], np.ndarray], OrthoTopCamera]:
    """The simulator's ceiling-camera video of ``scenario``: an orthographic top view of its arena.

    Args:
        scenario: the true scene (its walking humans move with time).
        px_per_m: image resolution, pixels per metre of floor (less where a frame would be wider than
            :data:`SIMULATED_VIDEO_MAX_SIDE_PX`).

    Returns:
        ``(frames, camera)``: ``frames(t_s)`` is the (H, W, 3) uint8 image at ``t_s`` seconds, taken by ``camera``.
    """
    width_m, height_m = scenario.arena.width_m, scenario.arena.height_m
    px_per_m = min(px_per_m, SIMULATED_VIDEO_MAX_SIDE_PX / max(width_m, height_m))  # bounded before allocation
    camera = OrthoTopCamera(
        width_m, height_m, max(16, round(width_m * px_per_m)), max(16, round(height_m * px_per_m))
    )

    def frames(t_s: float) -> np.ndarray:
        return render_topview(scenario, camera, t_s=t_s)

    return frames, camera


def _pose_stream(
    world: PerceivedWorld,
    video: tuple[Callable[[float], np.ndarray], Camera] | None,
    arena: Arena,
    parts: tuple[SceneReader, Retriever, PerceptionConfig],
    tracker: PerceivedWorldTracker,
    period_s: float,
    background: bool,
) -> PerceivedPoseStream | None:
    """The perceived obstacles' centres over time (``t_s -> (O, 2)`` metres), or None when nothing is tracked;
    ``background``: frames perceived on a worker thread (a backend on the wall clock)."""
    from impedance_diffusion.semantics.tracker import PerceivedPoseStream

    if not any(item.class_name in tracker.config.tracked_classes for item in world.items):
        return None
    if video is None:
        logger.warning(
            "perceived %s but no camera video or pose stream: they are flown around as standing still",
            ", ".join(sorted(tracker.config.tracked_classes)),
        )
        return None
    frames, frames_camera = video
    reader, retriever, perception = parts
    return PerceivedPoseStream(
        world, frames, frames_camera, reader, retriever, arena, tracker, period_s, perception, background
    )


def _plan_on_view(
    planner: Planner, view: RectifiedView, start_m, goal_m, world: Scenario | None = None
) -> Plan:
    """Plan on the rectified top view; the pixel path goes back to metres through the view's camera.

    Returns:
        The planner's plan with ``path_m`` (N, 2) metres whose ends are exactly ``start_m`` and ``goal_m``.

    Raises:
        InputError: if the planner returned fewer than two waypoints.
    """
    start_px, goal_px = view.camera.metres_to_pixels(np.array([start_m, goal_m]))
    occupancy = route_occupancy = None  # the planned world's free space (perceived or tracked), for validity
    if world is not None and getattr(planner, "accepts_occupancy", False):
        occupancy, route_occupancy = occupancy_estimates(world, view.camera)
    plan = plan_with_occupancy(
        planner, view.image, tuple(start_px), tuple(goal_px), occupancy, route_occupancy
    )
    path_m = view.camera.pixels_to_metres(np.asarray(plan.path_px, dtype=np.float64))
    if len(path_m) < 2:
        raise InputError(f"planner {plan.planner!r} returned fewer than two waypoints")
    path_m[0], path_m[-1] = start_m, goal_m
    return replace(plan, path_m=path_m)


def run_mission(
    image: np.ndarray,
    camera: Camera,
    start_m: tuple[float, float],
    goal_m: tuple[float, float],
    config: MissionConfig = MissionConfig(),
    *,
    arena: Arena | None = None,
    planner: Planner | None = None,
    reader: SceneReader | None = None,
    retriever: Retriever | None = None,
    backend: Backend | None = None,
    swarm: SwarmSettings | None = None,
    ground_truth: Scenario | None = None,
    video: tuple[Callable[[float], np.ndarray], Camera] | None = None,
    out_dir: str | Path | None = None,
    rng: np.random.Generator | None = None,
    background: np.ndarray | None = None,
) -> MissionResult:
    """Fly a mission from one image: rectify, perceive, retrieve, plan and fly from ``start_m`` to ``goal_m``.

    Args:
        image: (H, W, 3) uint8 RGB of the arena, taken by ``camera``.
        camera: the camera that took it (``camera.width_px x camera.height_px`` = the image's size).
        start_m, goal_m: start and goal on the floor, metres (arena frame).
        config: mission settings; they build every collaborator that is not injected.
        arena: the floor extent and flight altitude; None: the ground truth's, else an orthographic
            camera's coverage.
        planner: global planner; ``make_planner(config.planner, config.checkpoint, config.sampler)`` when None.
        reader: scene reader for ``semantics="perceive"``; ``make_reader(config.reader)`` when None.
        retriever: parameter retriever for ``semantics="perceive"``; the packaged database when None.
        backend: what flies the drones; the embedded simulator when None.
        swarm: the swarm's composition; None: the ground truth's, else the default (a leader, two followers).
        ground_truth: the true scenario, when there is one (the simulator's physics; with
            ``semantics="table"`` also the controller's obstacles); None: the perceived world is also the
            simulated one.
        video: with ``semantics="perceive"``, the camera's video during the flight, ``(frames, camera)`` with
            ``frames(t_s)`` the (H, W, 3) uint8 image ``camera`` takes at ``t_s`` seconds: the perceived
            humans are tracked in it every ``config.pose_stream_period_s`` and the controller flies around them
            where the video shows them (with or without a ground truth; without one, the simulated world keeps
            them where the image shows them, while a real backend's arena has them where they walk). None: the
            simulator's ceiling video of the ground truth (:func:`simulated_ceiling_video`) when there is one;
            without either, perceived humans are flown around where the image shows them (a warning says so).
        out_dir: output folder (``scene.png``, ``perception.json``, the plan files, the flight files,
            ``mission.json``); nothing is written when None.
        rng: generator for the start jitter and the simulator's noise.
        background: (H, W, 3) uint8, the same camera's view of the empty arena (the image's size), or None;
            with ``semantics="perceive"`` the footprints are then what differs from it (docs/cameras.md), with
            ``"table"`` it is refused (nothing would read it).

    Raises:
        InputError: an image (or background) that is not the camera's size, a camera view that misses the
            arena, a start or goal outside the arena or equal.
        ConfigError: a reader or retriever injected into a ``semantics="table"`` mission, ``"table"`` without
            a ground truth, or no arena known.
    """
    arena = _mission_arena(arena, camera, ground_truth)
    start, goal = check_mission_points(arena, start_m, goal_m)
    if config.semantics == "table":
        if reader is not None or retriever is not None:
            raise ConfigError(
                "mission: field 'semantics' = 'table': a reader or retriever was given but unused"
            )
        if ground_truth is None:
            raise ConfigError(
                "mission: field 'semantics' = 'table' needs a ground-truth scenario (tracked names)"
            )
        if background is not None:
            raise ConfigError("mission: field 'semantics' = 'table': a background was given but unused")
    if background is not None:
        check_background(background, image)
    arena_m = (arena.width_m, arena.height_m)
    # a camera that misses the arena fails before any model is loaded
    missed_fraction = check_camera_covers(camera, arena_m)
    check_ground_resolution(camera, arena_m, f"camera {type(camera).__name__}")  # no flying blind
    planner = (
        planner if planner is not None else make_planner(config.planner, config.checkpoint, config.sampler)
    )
    if config.validity is not None and hasattr(planner, "validity"):
        planner.validity = config.validity
    if swarm is None:
        swarm = ground_truth.swarm if ground_truth is not None else SwarmSettings()
    truth_world = None
    if ground_truth is not None:
        truth_world = replace(ground_truth, arena=arena, start_m=start, goal_m=goal, swarm=swarm)
    perception_dict = None
    controller_obstacles = None
    positions = None
    if config.semantics == "table":
        # the tracked world (e.g. motion-capture names) is what the controller and the planner know
        world = plan_world = truth_world
        parameters = default_parameter_table()
    else:
        from impedance_diffusion.semantics.tracker import PerceivedWorldTracker

        parts = _perception_parts(config, reader, retriever)
        tracker = PerceivedWorldTracker(arena)
        perceived = _perceive_world(image, camera, arena, parts, tracker, background)
        stream_parts = parts
        if video is None and truth_world is not None:
            # the simulator's own video is drawn in the flat look, whose floor colour model is exact
            video = simulated_ceiling_video(truth_world)
            stream_parts = (*parts[:2], replace(parts[2], footprints="floor-colour"))
        from impedance_diffusion.backends.base import WallClockPaced

        paced = isinstance(backend, WallClockPaced) and backend.paced_by_wall_clock
        positions = _pose_stream(
            perceived, video, arena, stream_parts, tracker, config.pose_stream_period_s, paced
        )
        plan_world = perceived.to_scenario(arena, start, goal, swarm)
        parameters = perceived.parameters
        perception_dict = perceived.to_dict()
        if truth_world is not None:  # the simulator keeps the truth, the controller flies what was perceived
            world, controller_obstacles = truth_world, plan_world.obstacles
        else:
            world = plan_world
            if positions is not None:  # the controller flies around the people where the video shows them
                controller_obstacles = plan_world.obstacles
    truth = "scenario" if truth_world is not None else "perceived"
    if truth_world is None and backend is not None and not isinstance(backend, SimulatedBackend):
        truth = "real"  # drones in the arena: the world itself; the controller flew the perceived one
    check_points_clear(plan_world, start, goal)  # before any model samples a plan
    view: RectifiedView | None = None
    if isinstance(planner, GeometryPlanner):
        plan = plan_on_scenario(planner, plan_world)
    elif config.plan_on == "perceived":
        plan = plan_on_scenario(planner, plan_world)
        rendered, render_camera = planner_view(planner, plan_world)
        view = RectifiedView(rendered, render_camera, FLOOR_RGB[0], 0.0)
    else:
        view = rectify_to_topview(image, camera, arena_m, planner_image_size_px(planner))
        plan = _plan_on_view(planner, view, start, goal, plan_world)
    if out_dir is not None:
        plan_view = view or rectify_to_topview(image, camera, arena_m, planner_image_size_px(planner))
        _write_mission_inputs(Path(out_dir), image, camera, arena_m, world, plan, plan_view, perception_dict)
    if not plan.valid and not config.allow_invalid:
        hint = invalid_plan_hint(plan_world, start, goal)
        raise InvalidPlanError(f"plan invalid, not flown: {plan.failure_reason} ({hint})")
    try:
        result = fly(
            world,
            plan.path_m,
            parameters,
            config.flight,
            out_dir,
            rng,
            backend,
            perceived_obstacles=controller_obstacles,
            perceived_positions=positions,
            replanner=replan_on_snapshot,
            perceived_velocities=None if positions is None else positions.velocities_m_s,
        )
    finally:
        if positions is not None:
            positions.close()
    if out_dir is not None:
        write_json_atomic(
            Path(out_dir) / "mission.json",
            {
                "scenario": world.name,
                "ground_truth": truth,
                "camera": type(camera).__name__,
                "image_size_px": [int(image.shape[1]), int(image.shape[0])],
                "arena_m": list(arena_m),
                "start_m": list(start),
                "goal_m": list(goal),
                "camera_missed_fraction": missed_fraction,
                "planner": plan.planner,
                "semantics": config.semantics,
                "perception": perception_dict,
                "plan_waypoints": len(plan.path_m),
                "plan_inference_ms": plan.inference_ms,
                "success": result.success,
                "failure_reason": result.failure_reason,
                "time_to_goal_s": result.time_to_goal_s,
            },
        )
    return MissionResult(plan, perception_dict, result, world, truth, view)


def _write_mission_inputs(
    out: Path,
    image: np.ndarray,
    camera: Camera,
    arena_m: tuple[float, float],
    world: Scenario,
    plan: Plan,
    view: RectifiedView,
    perception: dict | None,
) -> None:
    """``scene.png`` (the rectified top view), ``perception.json`` and the plan files (drawn on ``view``)."""
    import io

    from PIL import Image

    from impedance_diffusion.atomic_io import write_bytes_atomic
    from impedance_diffusion.planning.metrics import compute_path_metrics
    from impedance_diffusion.planning.outputs import write_plan_outputs
    from impedance_diffusion.planning.scenario_planning import reference_plan

    prepare_output_dir(out, "mission output folder")
    scene = rectify_to_topview(image, camera, arena_m, SCENE_IMAGE_PX).image
    buffer = io.BytesIO()
    Image.fromarray(scene).save(buffer, format="PNG")
    write_bytes_atomic(out / "scene.png", buffer.getvalue())
    if perception is not None:
        write_json_atomic(out / "perception.json", perception)
    try:
        reference = reference_plan(world).path_m
    except InputError:
        reference = None
    metrics = compute_path_metrics(plan.path_m, world.goal_m, world.clearance_fn(), reference).to_dict()
    write_plan_outputs(out, plan, view.image, world.arena.altitude_m, metrics)


def scenario_image_px(scenario: Scenario) -> int:
    """Side (px) of the ceiling image :func:`run_scenario_mission` renders.

    :data:`SCENARIO_IMAGE_PX`, or enough for 1.2 x the ground-resolution floor over the arena's longer side, at
    most :data:`SCENARIO_IMAGE_MAX_PX` (a larger arena is then refused by :func:`run_mission` as seen blind).
    """
    longest_m = max(scenario.arena.width_m, scenario.arena.height_m)
    return int(min(max(SCENARIO_IMAGE_PX, math.ceil(1.2 * MIN_GROUND_PX_PER_M * longest_m)), SCENARIO_IMAGE_MAX_PX))


def run_scenario_mission(
    scenario: Scenario,
    config: MissionConfig = MissionConfig(),
    *,
    camera: Camera | None = None,
    **kwargs: Any,
) -> MissionResult:
    """Fly ``scenario`` the image-first way: render its ceiling image, then :func:`run_mission` on it.

    The scenario is the mission's ground truth (the simulator's physics, the tracked obstacles), its start,
    goal, arena and swarm the mission's.

    Args:
        scenario: the scenario.
        config: mission settings.
        camera: the ceiling camera to render with; None: an orthographic square view of
            :func:`scenario_image_px` pixels.
        **kwargs: the keyword arguments of :func:`run_mission` (``planner``, ``reader``, ``backend``, ...).
    """
    camera = camera if camera is not None else scenario_camera(scenario, scenario_image_px(scenario))
    arena_m = (scenario.arena.width_m, scenario.arena.height_m)
    check_ground_resolution(camera, arena_m, f"{scenario.name}: ceiling camera")  # before rendering
    image = render_topview(scenario, camera)
    return run_mission(
        image, camera, scenario.start_m, scenario.goal_m, config, ground_truth=scenario, **kwargs
    )
