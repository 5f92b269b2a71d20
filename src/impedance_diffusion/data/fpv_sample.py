"""One first-person-view training sample: a random scene seen from the leader, and the visible part of its path.

The scene generators are those of the top view. The drone stands on free floor at the scenario's flight
altitude (at the start, or advanced along the A* path), facing roughly towards the goal (or along the path),
and the label is the world A* path projected into its FPV camera:

- the path runs from the drone's own floor point (drawn at the bottom centre of the view, where that point
  lies just below the image) through the visible floor, and is cut where it first leaves the image, is
  occluded or stops being floor;
- the goal blob is at the projected goal when the path stays visible all the way to it, else at the last
  visible path point (the sub-goal the planner must reach first);
- views with fewer than ``min_visible_path_px`` distinct path pixels are drawn again (the same rng, so samples
  stay deterministic).

Samples have the fields of :class:`~impedance_diffusion.data.sample.TopviewSample` (so they are stored by the
same shard code): the stored scenario's start is the drone's floor point, its description records the pose,
``occupancy`` is True where a pixel is not visible floor or its floor point is within ``inflate_m`` of an
obstacle, and ``camera_px_to_m`` is the camera's floor homography.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from impedance_diffusion.planning.astar import astar_grid, cells_rc_to_px
from impedance_diffusion.planning.diffusion.masks import make_target
from impedance_diffusion.scenes.arena import ArenaSceneConfig, generate_arena_scene
from impedance_diffusion.scenes.floorplan import FloorPlanConfig, generate_floorplan_scene
from impedance_diffusion.validation import (
    check_fields,
    check_int,
    check_non_negative,
    check_positive,
    check_range,
)
from impedance_diffusion.world.augment import AugmentConfig
from impedance_diffusion.world.camera import pixel_grid
from impedance_diffusion.world.fpv_camera import FPVCamera
from impedance_diffusion.world.fpv_render import FLOOR_ID, FPVRenderConfig, FPVScene, render_fpv
from impedance_diffusion.world.polyline import chaikin_smooth, cumulative_length, resample_by_spacing
from impedance_diffusion.world.render import occupancy_grid
from impedance_diffusion.world.scenario import Scenario
from impedance_diffusion.world.scenario_camera import scenario_camera

#: Bumped whenever a change to the generator changes the samples a seed produces.
FPV_GENERATOR_VERSION = 1


@dataclass(frozen=True)
class FPVSampleConfig:
    """How FPV samples are made.

    Attributes:
        resolution_px: image side (the model's is 64).
        floorplan_fraction: share of floor plans; the rest are paper-style arenas.
        inflate_m: obstacles are inflated by this radius before A* (and in the stored occupancy).
        augment_fraction: share of samples rendered with photometric augmentation.
        max_tries: draws per sample before giving up.
        pitch_down_deg: camera pitch below the horizontal.
        hfov_deg: camera horizontal field of view.
        yaw_noise_deg: standard deviation of the heading noise.
        goal_facing_fraction: share of views facing the goal; the others face along the path (1 m ahead).
        advance_fraction: share of views taken from a point along the path instead of the start.
        advance_max: such a point lies at most this fraction of the path length from the start.
        planning_resolution_px: side of the top-view A* grid.
        path_spacing_m: the world path is checked for visibility every this many metres.
        min_visible_path_px: fewest distinct visible path pixels of a kept view.
    """

    resolution_px: int = 64
    floorplan_fraction: float = 0.4
    inflate_m: float = 0.10
    augment_fraction: float = 0.7
    max_tries: int = 200
    pitch_down_deg: float = 25.0
    hfov_deg: float = 90.0
    yaw_noise_deg: float = 10.0
    goal_facing_fraction: float = 0.5
    advance_fraction: float = 0.5
    advance_max: float = 0.6
    planning_resolution_px: int = 96
    path_spacing_m: float = 0.03
    min_visible_path_px: int = 5
    arena: ArenaSceneConfig = ArenaSceneConfig()
    floorplan: FloorPlanConfig = FloorPlanConfig()
    augment: AugmentConfig = AugmentConfig()
    render: FPVRenderConfig = FPVRenderConfig()

    def __post_init__(self) -> None:
        check_fields(self, check_int, ("resolution_px",), 8)
        check_fields(self, check_int, ("max_tries", "min_visible_path_px"), 1)
        check_fields(self, check_int, ("planning_resolution_px",), 16)
        unit = (
            "floorplan_fraction",
            "augment_fraction",
            "goal_facing_fraction",
            "advance_fraction",
            "advance_max",
        )
        check_fields(self, check_range, unit, 0.0, 1.0)
        check_fields(self, check_non_negative, ("inflate_m", "yaw_noise_deg"))
        check_fields(self, check_positive, ("path_spacing_m",))
        check_fields(self, check_range, ("pitch_down_deg",), -90.0, 90.0, low_open=True, high_open=True)
        check_fields(self, check_range, ("hfov_deg",), 0.0, 180.0, low_open=True, high_open=True)


@dataclass(frozen=True)
class FPVSample:
    """Everything kept of one FPV sample (R the resolution, N path vertices in the image, M in the world)."""

    scenario: Scenario  # start_m = the drone's floor point
    scene_kind: str  # "arena" | "floorplan"
    image: np.ndarray  # (R, R, 3) uint8
    target: np.ndarray  # (3, R, R) float32 in [0, 1]
    occupancy: np.ndarray  # (R, R) bool: not visible floor, or floor within inflate_m of an obstacle
    start_px: np.ndarray  # (2,) bottom centre of the view
    goal_px: np.ndarray  # (2,) projected goal, or the sub-goal
    path_px: np.ndarray  # (N, 2) start pixel, then the visible path
    path_m: np.ndarray  # (N, 2) the same points on the floor
    camera_px_to_m: np.ndarray  # (3, 3) floor homography pixels -> metres
    camera: FPVCamera
    goal_visible: bool
    world_path_m: np.ndarray  # (M, 2) the whole world path from the drone's floor point to the goal
    floor_mask: np.ndarray  # (R, R) bool
    depth_m: np.ndarray  # (R, R) float


def _world_path(scene: Scenario, config: FPVSampleConfig) -> np.ndarray | None:
    """The smoothed A* path (M, 2) in metres from start to goal on a top-view grid, or None."""
    r = config.planning_resolution_px
    camera = scenario_camera(scene, r)
    occupancy = occupancy_grid(scene, camera, config.inflate_m)
    ends = np.rint(camera.metres_to_pixels(np.array([scene.start_m, scene.goal_m]))).astype(int)
    cells = [(int(v), int(u)) for u, v in ends]
    if any(not (0 <= c[0] < r and 0 <= c[1] < r) or occupancy[c] for c in cells) or cells[0] == cells[1]:
        return None
    grid_path = astar_grid(occupancy, cells[0], cells[1])
    if grid_path is None:
        return None
    path = camera.pixels_to_metres(cells_rc_to_px(grid_path.cells_rc))
    path[0], path[-1] = scene.start_m, scene.goal_m
    return chaikin_smooth(path, 2)


def _point_at(path: np.ndarray, s_m: float) -> tuple[np.ndarray, int]:
    """The point at arc length ``s_m`` and the index of the first vertex after it."""
    cum = cumulative_length(path)
    i = int(np.clip(np.searchsorted(cum, s_m, side="right"), 1, len(path) - 1))
    seg = cum[i] - cum[i - 1]
    frac = 0.0 if seg <= 0 else (s_m - cum[i - 1]) / seg
    return path[i - 1] + frac * (path[i] - path[i - 1]), i


def visible_path_run(
    camera: FPVCamera, scene: FPVScene, path_m: np.ndarray, spacing_m: float
) -> tuple[np.ndarray, np.ndarray, bool]:
    """The visible part of a floor path seen by ``camera``.

    The path is resampled every ``spacing_m``; its leading points that project below the image (the floor
    just in front of and under the drone) are skipped, then the run lasts while the points are on the image
    and the ray to them first hits the floor there (not occluded).

    Returns:
        ``(points_m, points_px, reaches_end)``: (K, 2) floor points and their (K, 2) pixels (K may be 0),
        and whether the run reaches the path's last point.
    """
    dense = resample_by_spacing(path_m, spacing_m)
    uv = camera.metres_to_pixels(dense)
    origin = np.asarray(camera.position_m, dtype=float)
    rel = np.hstack([dense, np.zeros((len(dense), 1))]) - origin
    dist = np.linalg.norm(rel, axis=1)
    hits = scene.cast(origin, rel / dist[:, None])
    with np.errstate(invalid="ignore"):
        below = np.isfinite(uv[:, 1]) & (uv[:, 1] >= camera.height_px - 0.5)
    visible = (
        camera.in_image(uv) & (hits.surface_id == FLOOR_ID) & (np.abs(hits.t_m - dist) <= 1e-6 + 1e-6 * dist)
    )
    i = 0
    while i < len(dense) and below[i] and not visible[i]:
        i += 1
    j = i
    while j < len(dense) and visible[j]:
        j += 1
    return dense[i:j], uv[i:j], bool(j == len(dense) and j > i)


def make_fpv_sample(rng: np.random.Generator, config: FPVSampleConfig = FPVSampleConfig()) -> FPVSample:
    """Draw scenes and poses until one gives a valid FPV sample.

    Args:
        rng: the only source of randomness (same state, same sample bytes).
        config: the generator settings.

    Raises:
        RuntimeError: no valid sample in ``config.max_tries`` draws (the settings are unusable).
    """
    r = config.resolution_px
    for _ in range(config.max_tries):
        floorplan = rng.random() < config.floorplan_fraction
        scene = (
            generate_floorplan_scene(rng, config.floorplan)
            if floorplan
            else generate_arena_scene(rng, config.arena)
        )
        if scene is None:
            continue
        path = _world_path(scene, config)
        if path is None:
            continue
        length = float(cumulative_length(path)[-1])
        if rng.random() < config.advance_fraction:
            pose, after = _point_at(path, float(rng.uniform(0, config.advance_max)) * length)
            path = np.vstack([pose, path[after:]])
        pose = path[0]
        if rng.random() < config.goal_facing_fraction:
            aim = path[-1]
        else:
            aim, _ = _point_at(path, min(1.0, float(cumulative_length(path)[-1])))
        yaw = math.atan2(aim[1] - pose[1], aim[0] - pose[0]) + math.radians(
            float(rng.normal(0.0, config.yaw_noise_deg))
        )
        yaw = math.atan2(math.sin(yaw), math.cos(yaw))
        camera = FPVCamera(
            (float(pose[0]), float(pose[1]), float(scene.arena.altitude_m)),
            yaw,
            config.pitch_down_deg,
            config.hfov_deg,
            r,
            r,
        )
        augmented = rng.random() < config.augment_fraction
        fpv_scene = FPVScene(scene, rng=rng, config=config.render)
        run_m, run_px, goal_visible = visible_path_run(camera, fpv_scene, path, config.path_spacing_m)
        if len(run_px) == 0 or len(np.unique(np.rint(run_px), axis=0)) < config.min_visible_path_px:
            continue
        view = render_fpv(
            scene,
            camera,
            rng=rng,
            augment=config.augment if augmented else None,
            config=config.render,
            scene=fpv_scene,
        )
        start_px = np.array([(r - 1) / 2, r - 1.0])
        goal_px = run_px[-1].copy()
        path_px = np.vstack([start_px, run_px])
        floor_m = camera.pixels_to_metres(pixel_grid(r, r))
        near = np.zeros(r * r, dtype=bool)
        on_floor = view.floor_mask.ravel()
        near[on_floor] = scene.clearance_m(floor_m[on_floor]) < config.inflate_m
        occupancy = (~on_floor | near).reshape(r, r)
        stored = replace(
            scene,
            start_m=(float(pose[0]), float(pose[1])),
            description=(
                f"fpv camera at ({pose[0]:.4f}, {pose[1]:.4f}, {scene.arena.altitude_m:.4f}) m, yaw {yaw:.5f} rad, "
                f"pitch down {config.pitch_down_deg:g} deg, hfov {config.hfov_deg:g} deg; "
                f"goal {'visible' if goal_visible else 'not visible (sub-goal)'}"
            ),
        )
        return FPVSample(
            scenario=stored,
            scene_kind="floorplan" if floorplan else "arena",
            image=view.image,
            target=make_target((r, r), start_px, goal_px, path_px),
            occupancy=occupancy,
            start_px=start_px,
            goal_px=goal_px,
            path_px=path_px,
            path_m=np.vstack([camera.pixels_to_metres(start_px[None]), run_m]),
            camera_px_to_m=camera.floor_homography(),
            camera=camera,
            goal_visible=goal_visible,
            world_path_m=path,
            floor_mask=view.floor_mask,
            depth_m=view.depth_m,
        )
    raise RuntimeError(
        f"no valid FPV sample after {config.max_tries} draws; the generator settings are unusable"
    )
