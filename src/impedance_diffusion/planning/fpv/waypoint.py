"""What one FPV view tells the planner: free floor, its occupancy estimate, and the next target.

Everything here uses only what the drone knows: the view (image, floor mask, depth), its own camera pose and
the goal's position in metres. Obstacles outside the view are unknown.

The **target**: the goal when it is visible (in the view with the margin, not occluded) and its pixel is
4-connected to the start blob through free cells of the leg's occupancy estimate; else the waypoint rule's point
(a visible goal cut off in this view keeps being the target only when no waypoint makes progress).

The **waypoint rule**: among the *free* visible floor pixels -- floor whose floor point keeps
``waypoint_clearance_m`` from every visible floor edge, at most ``max_waypoint_range_m`` from the drone,
``edge_margin_px`` inside the left, right and top image edges, and connected through free floor to the bottom rows
of the view (where the drone enters it) -- pick the one with the smallest cost-to-go. With a
:class:`~impedance_diffusion.planning.fpv.floor_map.FloorMap` of the views so far (``waypoint_cost="map"``) the
cost-to-go is the straight-line distance to the goal where no seen obstacle stands on that line, else the way
round the seen obstacles (pixels the seen obstacles cut off from the goal are dropped); without one
(``"straight"``) it is the straight-line distance. Ties go to the pixel nearest the image centre column. When no
pixel qualifies (a drone that starts next to an obstacle), the clearance is lowered in steps down to
``occupancy_inflate_m``. The waypoint must lower the drone's own cost-to-go by ``min_progress_m``, else the stage
finds no waypoint.

A *visible floor edge* is a floor pixel with a 4-neighbour that is not floor: the foot of an obstacle, a wall,
or floor hidden behind something. Image borders are not edges.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import label
from scipy.spatial import cKDTree

from impedance_diffusion.planning.fpv.config import FPVPlannerConfig
from impedance_diffusion.planning.fpv.floor_map import FloorMap
from impedance_diffusion.world.camera import pixel_grid
from impedance_diffusion.world.fpv_camera import FPVCamera
from impedance_diffusion.world.fpv_render import FPVRender

#: Rows at the bottom of the view through which the drone enters it (reachable free floor touches them).
ENTRY_ROWS = 4


@dataclass(frozen=True)
class ViewFloor:
    """The visible floor of one view (H, W the image size).

    Attributes:
        floor_m: (H, W, 2) floor point of each pixel in metres (NaN at or above the horizon).
        floor: (H, W) bool visible floor.
        edge_clearance_m: (H, W) floor distance from each floor pixel's point to the nearest visible floor
            edge, metres (inf when the view has no edge; NaN off the floor).
    """

    floor_m: np.ndarray
    floor: np.ndarray
    edge_clearance_m: np.ndarray


@dataclass(frozen=True)
class StageTarget:
    """Where one FPV leg goes.

    Attributes:
        target_m: (2,) floor point of the leg's end, metres.
        target_px: (2,) its pixel ``(u, v)`` in the view (NaN for a direct leg).
        rule: ``"goal"`` (the goal is visible), ``"waypoint"`` (the waypoint rule) or ``"direct"`` (the goal is
            too close to plan: a straight segment).
        cost_to_go_m: straight-line distance from ``target_m`` to the goal.
    """

    target_m: np.ndarray
    target_px: np.ndarray
    rule: str
    cost_to_go_m: float


class NoWaypointError(Exception):
    """No visible free floor brings the drone closer to the goal (the message says why)."""


def view_floor(camera: FPVCamera, view: FPVRender) -> ViewFloor:
    """The floor points, visible floor and edge clearance of ``view`` seen by ``camera``."""
    h, w = camera.height_px, camera.width_px
    floor_m = camera.pixels_to_metres(pixel_grid(w, h)).reshape(h, w, 2)
    floor = np.asarray(view.floor_mask, dtype=bool) & np.all(np.isfinite(floor_m), axis=-1)
    edge = np.zeros_like(floor)
    edge[1:, :] |= floor[1:, :] & ~floor[:-1, :]
    edge[:-1, :] |= floor[:-1, :] & ~floor[1:, :]
    edge[:, 1:] |= floor[:, 1:] & ~floor[:, :-1]
    edge[:, :-1] |= floor[:, :-1] & ~floor[:, 1:]
    clearance = np.full((h, w), np.nan)
    if edge.any():
        dist, _ = cKDTree(floor_m[edge]).query(floor_m[floor])
        clearance[floor] = dist
    else:
        clearance[floor] = np.inf
    return ViewFloor(floor_m, floor, clearance)


def view_occupancy(
    floor: ViewFloor,
    inflate_m: float,
    start_m: np.ndarray | None = None,
    start_free_m: float = 0.0,
    goal_m: np.ndarray | None = None,
    goal_free_m: float = 0.0,
) -> np.ndarray:
    """(H, W) bool occupancy estimate of a view: not visible floor, or floor within ``inflate_m`` of an edge.

    Floor within ``start_free_m`` of ``start_m`` (the start blob's floor point) is left free, so that a leg can
    leave a start close to an obstacle, and floor within ``goal_free_m`` of ``goal_m`` (a visible mission
    goal, whose clearance the mission guarantees) so that a leg can reach a goal next to an occlusion edge;
    non-floor pixels stay blocked.
    """
    near = np.zeros_like(floor.floor)
    near[floor.floor] = floor.edge_clearance_m[floor.floor] < inflate_m
    for point_m, radius_m in ((start_m, start_free_m), (goal_m, goal_free_m)):
        if point_m is not None and radius_m > 0:
            offset = floor.floor_m - np.asarray(point_m, dtype=float)
            with np.errstate(invalid="ignore"):
                near &= ~(np.hypot(offset[..., 0], offset[..., 1]) < radius_m)
    return ~floor.floor | near


def start_pixel(camera: FPVCamera) -> tuple[float, float]:
    """The start blob's pixel ``(u, v)``: the bottom centre of the view (where the drone enters it)."""
    return ((camera.width_px - 1) / 2, camera.height_px - 1.0)


def leg_occupancy(
    camera: FPVCamera, floor: ViewFloor, config: FPVPlannerConfig, goal_m: np.ndarray | None = None
) -> np.ndarray:
    """(H, W) bool occupancy estimate a leg is judged against (:func:`view_occupancy` with the configured
    margins; ``goal_m``: the leg ends at this visible goal, whose surroundings are freed)."""
    start_floor_m = camera.pixels_to_metres(np.array([start_pixel(camera)]))[0]
    return view_occupancy(
        floor,
        config.occupancy_inflate_m,
        start_floor_m,
        config.start_free_m,
        goal_m,
        config.goal_free_m if goal_m is not None else 0.0,
    )


def goal_reachable(
    camera: FPVCamera, floor: ViewFloor, goal_m: np.ndarray, goal_uv: np.ndarray, config: FPVPlannerConfig
) -> bool:
    """Whether the goal pixel is 4-connected to the start blob through free cells of the leg's occupancy
    estimate (a leg that must squeeze between occlusion edges to reach a visible goal cannot be valid)."""
    free = ~leg_occupancy(camera, floor, config, goal_m)
    labels, _ = label(free)
    u0 = (camera.width_px - 1) / 2
    starts = {int(labels[camera.height_px - 1, c]) for c in {int(np.floor(u0)), int(np.ceil(u0))}} - {0}
    col = min(max(int(round(float(goal_uv[0]))), 0), camera.width_px - 1)
    row = min(max(int(round(float(goal_uv[1]))), 0), camera.height_px - 1)
    return int(labels[row, col]) in starts


def _inside_margin(uv: np.ndarray, camera: FPVCamera, margin_px: int) -> np.ndarray:
    """(N,) bool: pixels at least ``margin_px`` from the left, right and top edges and on the image."""
    with np.errstate(invalid="ignore"):
        return (
            camera.in_image(uv)
            & (uv[:, 0] >= margin_px - 0.5)
            & (uv[:, 0] <= camera.width_px - 0.5 - margin_px)
            & (uv[:, 1] >= margin_px - 0.5)
        )


def goal_visible(camera: FPVCamera, view: FPVRender, goal_m: np.ndarray, margin_px: int) -> np.ndarray | None:
    """The goal's pixel when the goal floor point is in the view (with the margin) and not occluded, else None."""
    uv = camera.metres_to_pixels(np.asarray(goal_m, dtype=float)[None])
    if not (np.all(np.isfinite(uv)) and _inside_margin(uv, camera, margin_px)[0]):
        return None
    col, row = (int(round(float(x))) for x in uv[0])
    col = min(max(col, 0), camera.width_px - 1)
    row = min(max(row, 0), camera.height_px - 1)
    if not view.floor_mask[row, col]:
        return None
    dist = math.dist((*goal_m, 0.0), camera.position_m)
    if view.depth_m[row, col] < dist - max(0.05, 0.05 * dist):  # something stands before the goal
        return None
    return uv[0]


def _clearance_ladder(config: FPVPlannerConfig) -> list[float]:
    """Waypoint clearances tried in turn: the configured one, then smaller down to the occupancy inflation
    (a drone that starts close to an obstacle sees no floor with the full clearance at the bottom of its view)."""
    high, low = config.waypoint_clearance_m, min(config.occupancy_inflate_m, config.waypoint_clearance_m)
    return [high, *(v for v in (0.6 * high, low) if v < high)]


def _candidates(
    camera: FPVCamera, floor: ViewFloor, here: np.ndarray, clearance_m: float, config: FPVPlannerConfig
) -> np.ndarray:
    """(H * W,) bool waypoint candidates at one clearance (module docstring)."""
    h, w = camera.height_px, camera.width_px
    pts = floor.floor_m.reshape(-1, 2)
    with np.errstate(invalid="ignore"):
        free = (
            floor.floor.ravel()
            & (floor.edge_clearance_m.ravel() >= clearance_m)
            & (np.hypot(*(pts - here).T) <= config.max_waypoint_range_m)
        )
    labels, count = label(free.reshape(h, w))
    entry = np.unique(labels[h - ENTRY_ROWS :, :])
    reachable = np.isin(labels, entry[entry > 0]).ravel() if count else np.zeros(h * w, dtype=bool)
    return reachable & _inside_margin(pixel_grid(w, h), camera, config.edge_margin_px)


def choose_target(
    camera: FPVCamera,
    view: FPVRender,
    goal_m: np.ndarray,
    config: FPVPlannerConfig,
    floor: ViewFloor | None = None,
    floor_map: FloorMap | None = None,
) -> StageTarget:
    """The end of the next leg: the goal when visible, else the waypoint rule's point (module docstring).

    ``floor`` is :func:`view_floor` of the view when already computed (it is then not recomputed);
    ``floor_map``: the views seen so far, this one included (None: the straight-line cost-to-go).

    Raises:
        NoWaypointError: the goal is not visible and no free visible floor point makes progress.
    """
    goal = np.asarray(goal_m, dtype=float)
    here = np.asarray(camera.floor_point_below_m)
    to_goal = float(np.hypot(*(goal - here)))
    if to_goal <= config.direct_goal_m:
        return StageTarget(goal.copy(), np.full(2, np.nan), "direct", 0.0)
    uv = goal_visible(camera, view, goal, config.edge_margin_px)
    floor = view_floor(camera, view) if floor is None else floor
    if uv is not None:
        if goal_reachable(camera, floor, goal, uv, config):
            return StageTarget(goal.copy(), uv, "goal", 0.0)
        try:  # the goal is visible but cut off in this view: go round through a waypoint if one makes progress
            return _waypoint(camera, floor, here, goal, to_goal, config, floor_map)
        except NoWaypointError:
            return StageTarget(goal.copy(), uv, "goal", 0.0)
    return _waypoint(camera, floor, here, goal, to_goal, config, floor_map)


def _waypoint(
    camera: FPVCamera,
    floor: ViewFloor,
    here: np.ndarray,
    goal: np.ndarray,
    to_goal: float,
    config: FPVPlannerConfig,
    floor_map: FloorMap | None,
) -> StageTarget:
    """The waypoint rule's point (module docstring); raises :class:`NoWaypointError`."""
    grid = pixel_grid(camera.width_px, camera.height_px)
    pts = floor.floor_m.reshape(-1, 2)
    for clearance_m in _clearance_ladder(config):
        candidates = _candidates(camera, floor, here, clearance_m, config)
        if candidates.any():
            break
    else:
        raise NoWaypointError("no free visible floor reachable from the bottom of the view")
    idx = np.flatnonzero(candidates)
    cost, here_cost = np.hypot(*(pts[idx] - goal).T), to_goal
    if floor_map is not None:
        radius_m = floor_map.config.inflate_m + floor_map.config.cell_m
        mapped = floor_map.cost_to_goal_m(pts[idx], radius_m)
        here_mapped = float(floor_map.cost_to_goal_m(here[None], radius_m)[0])
        if (
            np.isfinite(here_mapped) and np.isfinite(mapped).any()
        ):  # else the seen obstacles enclose the drone
            keep = np.isfinite(mapped)
            idx, cost, here_cost = idx[keep], mapped[keep], here_mapped
    centre = np.abs(grid[idx, 0] - (camera.width_px - 1) / 2)
    order = np.lexsort((centre, np.round(cost, 6)))[0]
    best, best_cost = idx[order], float(cost[order])
    if best_cost > here_cost - config.min_progress_m:
        raise NoWaypointError(
            f"no free visible floor brings the drone {config.min_progress_m:g} m closer to the goal "
            f"(best {here_cost - best_cost:.2f} m)"
        )
    return StageTarget(pts[best].copy(), grid[best].copy(), "waypoint", best_cost)
