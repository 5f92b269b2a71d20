"""Planning on a scenario: the one place that turns a scenario and a :class:`Planner` into a path in metres.

It owns the scenario's top-view camera (:func:`scenario_camera`), the input size a planner asks for
(``planner.image_size_px``), planning any planner on a scenario (:func:`plan_on_scenario`: render, plan, map
to metres, put the ends exactly on the scenario's start and goal), the A* policy every command flies
(:class:`ScenarioAStarPlanner`), the A* reference path the path metrics compare against
(:func:`reference_plan`), and building a planner by name (:func:`make_planner`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from impedance_diffusion.errors import ConfigError, InputError, field_error, short_repr
from impedance_diffusion.planning.astar import AStarPlanner
from impedance_diffusion.planning.base import Plan, Planner
from impedance_diffusion.planning.person_margin import check_person_margin, person_plan_margin_m
from impedance_diffusion.validation import check_int, check_non_negative
from impedance_diffusion.world.camera import OrthoTopCamera, pixel_grid
from impedance_diffusion.world.palette import FLOOR_RGB
from impedance_diffusion.world.render import occupancy_grid, render_topview
from impedance_diffusion.world.scenario import Scenario
from impedance_diffusion.world.scenario_camera import scenario_camera  # noqa: F401  (re-exported: the one owner)

if TYPE_CHECKING:
    from impedance_diffusion.planning.diffusion.config import SamplerConfig

PLANNER_NAMES = ("diffusion", "astar")
#: The FPV planner (Diffusion Planner 2, :mod:`impedance_diffusion.planning.fpv`): plans on scenarios only.
FPV_PLANNER_NAME = "fpv"
#: Grid side (pixels) and obstacle inflation (metres) of :func:`reference_plan`: those the data set labels with.
REFERENCE_IMAGE_PX = 64
REFERENCE_INFLATE_M = 0.10


@runtime_checkable
class GeometryPlanner(Protocol):
    """A planner that can use a scenario's exact obstacle geometry instead of its rendered image."""

    name: str
    image_size_px: int

    def plan_scenario(self, scenario: Scenario) -> Plan:
        """Plan on ``scenario``; ``path_px`` in :func:`scenario_camera` ``(scenario, image_size_px)`` pixels."""
        ...


def start_goal_px(scenario: Scenario, camera: OrthoTopCamera) -> tuple[np.ndarray, np.ndarray]:
    """Start and goal as (2,) pixel coordinates ``(u, v)`` in ``camera``."""
    uv = camera.metres_to_pixels(np.array([scenario.start_m, scenario.goal_m]))
    return uv[0], uv[1]


def planner_image_size_px(planner: Planner) -> int:
    """The side in pixels of the square top view ``planner`` plans on (its ``image_size_px``).

    Raises:
        ConfigError: if the planner does not state a positive integer ``image_size_px``.
    """
    size = getattr(planner, "image_size_px", None)
    if isinstance(size, bool) or not isinstance(size, int | np.integer) or size < 1:
        raise field_error(
            f"planner {getattr(planner, 'name', type(planner).__name__)!r}",
            "image_size_px",
            size,
            "must be a positive integer to plan on a scenario",
        )
    return int(size)


def planner_view(planner: Planner, scenario: Scenario) -> tuple[np.ndarray, OrthoTopCamera]:
    """The scenario's top view at the planner's input size: an (S, S, 3) uint8 image and its camera."""
    camera = scenario_camera(scenario, planner_image_size_px(planner))
    return render_topview(scenario, camera), camera


def snap_ends(plan: Plan, scenario: Scenario) -> Plan:
    """A copy of ``plan`` whose ``path_m`` (N, 2) starts exactly at the scenario's start and ends at its goal.

    Raises:
        InputError: if the plan has no metric path or fewer than two waypoints.
    """
    if plan.path_m is None or len(plan.path_m) < 2:
        raise InputError(
            f"plan of {short_repr(plan.planner)} has no metric path of two or more waypoints to snap"
        )
    path_m = np.array(plan.path_m, dtype=np.float64)
    path_m[0], path_m[-1] = scenario.start_m, scenario.goal_m
    return replace(plan, path_m=path_m)


def plan_on_scenario(planner: Planner, scenario: Scenario) -> Plan:
    """Plan ``scenario`` with ``planner``; the path runs exactly from the scenario's start to its goal.

    A :class:`GeometryPlanner` (the A* policy) plans on the scenario's obstacle geometry; any other planner
    gets the top view rendered by :func:`planner_view` and its start and goal pixels, and its pixel path is
    mapped to metres with that camera. A planner that judges its candidates against an occupancy estimate
    (``accepts_occupancy``, the diffusion planner) also gets the scenario's, obstacles inflated by 0.10 m and
    people by their Table I separation (:func:`~impedance_diffusion.planning.validity.occupancy_estimates`).

    Returns:
        The planner's :class:`Plan` (metadata kept) with ``path_px`` in the camera's pixels and ``path_m``
        (N, 2) metres, first and last waypoints equal to ``scenario.start_m`` and ``scenario.goal_m``.
    """
    if isinstance(planner, GeometryPlanner):
        return snap_ends(planner.plan_scenario(scenario), scenario)
    from impedance_diffusion.planning.validity import occupancy_estimates, plan_with_occupancy

    image, camera = planner_view(planner, scenario)
    start_px, goal_px = start_goal_px(scenario, camera)
    occupancy, route_occupancy = (
        occupancy_estimates(scenario, camera) if getattr(planner, "accepts_occupancy", False) else (None, None)
    )
    plan = plan_with_occupancy(planner, image, tuple(start_px), tuple(goal_px), occupancy, route_occupancy)
    path_m = camera.pixels_to_metres(np.asarray(plan.path_px, dtype=np.float64))
    return snap_ends(replace(plan, path_m=path_m), scenario)


@dataclass(frozen=True)
class AStarPolicyConfig:
    """Settings of the A* policy that flights use.

    Attributes:
        image_size_px: side of the square occupancy grid, pixels (one cell per pixel).
        inflations_m: obstacle inflation radii tried in order, metres; the first that leaves a path wins
            (the largest clearance the scene allows).
        hard_margin_m: cells within this distance of an obstacle stay blocked even inside the freed discs.
        endpoint_margin_m: the discs freed around start and goal have radius inflation plus this, metres.
        person_margin_m: people (soft obstacles) are inflated by at least this, metres from the drone's
            centre to the person's footprint, at every inflation tried; at least (and by default)
            :func:`~impedance_diffusion.planning.person_margin.person_plan_margin_m` (Table I's person
            separation plus the drone radius).
        floor_tolerance: on a bare image (:meth:`ScenarioAStarPlanner.plan`), a pixel is floor when every
            channel is within this many levels (0-255) of a floor colour.
    """

    image_size_px: int = 96
    inflations_m: tuple[float, ...] = (0.45, 0.4, 0.35, 0.3, 0.25, 0.2, 0.15, 0.1)
    hard_margin_m: float = 0.08
    endpoint_margin_m: float = 0.06
    person_margin_m: float = field(default_factory=person_plan_margin_m)
    floor_tolerance: int = 24

    def __post_init__(self) -> None:
        src = "AStarPolicyConfig"
        check_int(src, "image_size_px", self.image_size_px, 8)
        check_int(src, "floor_tolerance", self.floor_tolerance, 0)
        inflations = tuple(self.inflations_m)
        if not inflations:
            raise field_error(src, "inflations_m", self.inflations_m, "must name at least one radius")
        for value in inflations:
            check_non_negative(src, "inflations_m", value)
        object.__setattr__(self, "inflations_m", tuple(float(v) for v in inflations))
        for name in ("hard_margin_m", "endpoint_margin_m"):
            check_non_negative(src, name, getattr(self, name))
        check_person_margin(src, "person_margin_m", self.person_margin_m)


class ScenarioAStarPlanner:
    """The A* policy: A* on the scenario's occupancy grid with the largest obstacle inflation that leaves a path.

    Obstacles are inflated by the first of ``config.inflations_m`` that leaves a path, people by at least
    ``config.person_margin_m`` at every radius (no radius lets a plan graze a person); discs of that radius
    (plus ``endpoint_margin_m``) around the start and the goal are freed, except within ``hard_margin_m`` of
    an obstacle, so a start or goal near an obstacle stays reachable.

    Args:
        config: policy settings (defaults when None).
    """

    name = "astar"

    def __init__(self, config: AStarPolicyConfig | None = None) -> None:
        config = config if config is not None else AStarPolicyConfig()
        if not isinstance(config, AStarPolicyConfig):
            raise field_error("ScenarioAStarPlanner", "config", config, "must be an AStarPolicyConfig")
        self.config = config
        self._grid = AStarPlanner()

    @property
    def image_size_px(self) -> int:
        """Side of the square grid (and of the top view) the policy plans on, pixels."""
        return self.config.image_size_px

    def plan_scenario(self, scenario: Scenario) -> Plan:
        """Plan on the scenario's geometry; ``path_px`` in :func:`scenario_camera` pixels, ``path_m`` metres.

        Returns:
            The plan; ``info`` adds ``inflate_m`` (the radius used) and ``image_size_px``.

        Raises:
            InputError: if no inflation radius leaves a path.
        """
        size = self.image_size_px
        camera = scenario_camera(scenario, size)
        start_px, goal_px = start_goal_px(scenario, camera)
        floor_m = camera.pixels_to_metres(pixel_grid(size, size)).reshape(size, size, 2)
        hard = occupancy_grid(scenario, camera, self.config.hard_margin_m)
        for inflation_m in self.config.inflations_m:
            occupied = occupancy_grid(
                scenario, camera, inflation_m, person_margin_m=self.config.person_margin_m
            )
            for point_m in (scenario.start_m, scenario.goal_m):
                near = np.hypot(floor_m[..., 0] - point_m[0], floor_m[..., 1] - point_m[1])
                occupied[(near < inflation_m + self.config.endpoint_margin_m) & ~hard] = False
            try:
                plan = self._grid.plan_on_grid(
                    occupied, tuple(start_px), tuple(goal_px), camera.pixels_to_metres
                )
            except InputError:
                continue
            return replace(plan, info={**plan.info, "inflate_m": inflation_m, "image_size_px": size})
        raise InputError(f"A*: no path for scenario {short_repr(scenario.name)} at any inflation radius")

    def plan(self, image: np.ndarray, start_px: tuple[float, float], goal_px: tuple[float, float]) -> Plan:
        """Plan on a bare top-view image: A* over its non-floor pixels (no metric inflation: no scale known).

        Args:
            image: (H, W, 3) uint8 top view.
            start_px: start ``(u, v)`` in pixels.
            goal_px: goal ``(u, v)`` in pixels.

        Raises:
            InputError: malformed image, start / goal outside it or on an obstacle, or no path.
        """
        return self._grid.plan_on_grid(floor_occupancy(image, self.config.floor_tolerance), start_px, goal_px)


def replan_on_snapshot(world: Scenario, start_m: np.ndarray, goal_m: np.ndarray) -> np.ndarray:
    """A new path on a snapshot of the flown world (the flight's ``Replanner``): the A* policy on its geometry.

    Args:
        world: the world as seen now (obstacles standing where they are, see
            :func:`impedance_diffusion.flight.replan.snapshot_world`).
        start_m, goal_m: (2,) the leader's position and the goal, metres.

    Returns:
        (N, 2) path in metres from ``start_m`` to ``goal_m``.

    Raises:
        InputError: no inflation radius leaves a path.
    """
    start, goal = np.asarray(start_m, float).reshape(2), np.asarray(goal_m, float).reshape(2)
    snapshot = replace(
        world, start_m=(float(start[0]), float(start[1])), goal_m=(float(goal[0]), float(goal[1]))
    )
    return plan_on_scenario(ScenarioAStarPlanner(), snapshot).path_m


def floor_occupancy(image: np.ndarray, tolerance: int) -> np.ndarray:
    """(H, W) bool, True where a pixel of an (H, W, 3) uint8 top view is not floor-coloured (an obstacle)."""
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8 or img.size == 0:
        raise InputError(f"image must be a non-empty (H, W, 3) uint8 array, got {img.dtype} {img.shape}")
    rgb = img.astype(np.int16)[:, :, None, :]
    floors = np.asarray(FLOOR_RGB, dtype=np.int16)[None, None]
    return ~np.any(np.all(np.abs(rgb - floors) <= tolerance, axis=-1), axis=-1)


def reference_plan(
    scenario: Scenario, size_px: int = REFERENCE_IMAGE_PX, inflate_m: float = REFERENCE_INFLATE_M
) -> Plan:
    """The shortest A* path the path metrics compare against (``length_ratio_astar``).

    Planned as the training data labels its paths (``size_px`` and ``inflate_m`` default to the data set's
    :class:`~impedance_diffusion.data.sample.TopviewSampleConfig`), so planners are measured against the paths
    the learned planner was taught. This is a measuring stick, not the flown A* policy.

    Args:
        scenario: the scene.
        size_px: side of the square occupancy grid, pixels.
        inflate_m: obstacle inflation, metres.

    Raises:
        InputError: if start or goal is blocked or the goal cannot be reached.
    """
    camera = scenario_camera(scenario, size_px)
    occupied = occupancy_grid(scenario, camera, inflate_m)
    start_px, goal_px = start_goal_px(scenario, camera)
    plan = AStarPlanner().plan_on_grid(occupied, tuple(start_px), tuple(goal_px), camera.pixels_to_metres)
    return snap_ends(
        replace(plan, info={**plan.info, "image_size_px": size_px, "inflate_m": inflate_m}), scenario
    )


def make_planner(
    name: str,
    checkpoint: str | os.PathLike | None = None,
    sampler: SamplerConfig | None = None,
) -> Planner:
    """The planner called ``name``: ``"astar"`` (the A* policy), ``"diffusion"`` or ``"fpv"`` (two-stage FPV).

    Args:
        name: planner name.
        checkpoint: diffusion checkpoint folder (the shipped one when None; for ``fpv`` the shipped FPV
            checkpoint, an error while none is shipped).
        sampler: diffusion sampler settings (the checkpoint's defaults when None).

    Raises:
        ConfigError: unknown name, or a checkpoint / sampler given to the A* policy.
        CheckpointError: a missing or unreadable checkpoint.
    """
    if name == "astar":
        if checkpoint is not None or sampler is not None:
            raise ConfigError("planner 'astar': takes no checkpoint or sampler settings")
        return ScenarioAStarPlanner()
    if name == "diffusion":
        from impedance_diffusion.assets import TOPVIEW_CHECKPOINT
        from impedance_diffusion.planning.diffusion.planner import DiffusionPlanner

        folder = Path(checkpoint) if checkpoint is not None else TOPVIEW_CHECKPOINT
        return DiffusionPlanner.from_pretrained(folder, sampler=sampler)
    if name == FPV_PLANNER_NAME:
        from impedance_diffusion.planning.diffusion.planner import DiffusionPlanner
        from impedance_diffusion.planning.fpv import TwoStageFPVPlanner, require_fpv_checkpoint

        folder = require_fpv_checkpoint(checkpoint)
        if sampler is None:  # the FPV legs' defaults (fpv_leg_sampler) on the checkpoint's settings
            from impedance_diffusion.planning.diffusion.model import sampler_defaults
            from impedance_diffusion.planning.fpv import fpv_leg_sampler

            sampler = fpv_leg_sampler(sampler_defaults(folder))
        return TwoStageFPVPlanner(DiffusionPlanner.from_pretrained(folder, sampler=sampler, kind="fpv"))
    raise field_error("planner", "name", name, f"must be one of {[*PLANNER_NAMES, FPV_PLANNER_NAME]}")
