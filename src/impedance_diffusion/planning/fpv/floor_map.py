"""What the drone has seen so far, on a top-down grid, and its optimistic cost-to-go to the goal.

Each FPV view adds to a :class:`FloorMap` (a square-cell grid over the start-goal box padded by ``pad_m``):

* **seen obstacle** cells: the floor position of every non-floor pixel's hit point (camera centre plus depth
  along the pixel's ray) at most ``max_height_m`` above the floor -- obstacle sides and walls, not the ceiling
  or a gate's top bar above the flight altitude. They are inflated by ``inflate_m`` (which also closes the gaps
  between the hit points of far pixels);
* every other cell is free: seen floor, and unknown floor taken as free (the free-space assumption of
  exploration planners).

:meth:`FloorMap.cost_to_go_m` is the shortest 8-connected path length from each cell to the goal that
avoids the inflated seen obstacles: straight-line distance where nothing was seen in between, the way round
a seen wall otherwise, and infinite in a pocket that the seen obstacles close off from the goal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import binary_dilation, minimum_filter
from skimage.graph import MCP_Geometric

from impedance_diffusion.validation import check_fields, check_non_negative, check_positive
from impedance_diffusion.world.fpv_camera import FPVCamera
from impedance_diffusion.world.fpv_render import FPVRender


@dataclass(frozen=True)
class FloorMapConfig:
    """Grid of the seen-floor map.

    Attributes:
        cell_m: side of a map cell, metres.
        pad_m: the map covers the start-goal bounding box grown by this much on every side, metres.
        inflate_m: seen obstacle cells are grown by this radius, metres.
        max_height_m: a non-floor hit point is an obstacle when it lies at most this high above the floor,
            metres (the flight altitude plus a margin; higher hits are the ceiling or overhead bars).
    """

    cell_m: float = 0.05
    pad_m: float = 2.0
    inflate_m: float = 0.15
    max_height_m: float = 1.3

    def __post_init__(self) -> None:
        check_fields(self, check_positive, ("cell_m", "max_height_m"))
        check_fields(self, check_non_negative, ("pad_m", "inflate_m"))


class FloorMap:
    """Seen obstacles and seen floor of the views so far, and the cost-to-go to ``goal_m`` (module docstring).

    Args:
        start_m: (2,) start of the plan, metres.
        goal_m: (2,) goal, metres.
        config: grid settings (defaults when None).
    """

    def __init__(self, start_m: np.ndarray, goal_m: np.ndarray, config: FloorMapConfig | None = None) -> None:
        self.config = config if config is not None else FloorMapConfig()
        start, goal = np.asarray(start_m, dtype=float), np.asarray(goal_m, dtype=float)
        self.goal_m = goal
        self.origin_m = np.minimum(start, goal) - self.config.pad_m
        extent = np.maximum(start, goal) + self.config.pad_m - self.origin_m
        self.shape = tuple(int(np.ceil(e / self.config.cell_m)) + 1 for e in extent[::-1])  # (rows, cols)
        self.obstacle = np.zeros(self.shape, dtype=bool)
        self._cost: np.ndarray | None = None
        self._blocked: np.ndarray | None = None

    def cells(self, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(rows, cols, inside)`` of (N, 2) points in metres (rows/cols clipped to the grid)."""
        p = np.asarray(points_m, dtype=float).reshape(-1, 2)
        with np.errstate(invalid="ignore"):
            ij = np.floor((p - self.origin_m) / self.config.cell_m + 0.5)
        ok = np.all(np.isfinite(ij), axis=1)
        ij = np.where(ok[:, None], ij, 0).astype(np.int64)
        inside = (
            ok & (ij[:, 0] >= 0) & (ij[:, 0] < self.shape[1]) & (ij[:, 1] >= 0) & (ij[:, 1] < self.shape[0])
        )
        return np.clip(ij[:, 1], 0, self.shape[0] - 1), np.clip(ij[:, 0], 0, self.shape[1] - 1), inside

    def add_view(self, camera: FPVCamera, view: FPVRender, floor: np.ndarray) -> None:
        """Add one view's obstacles: the hit points of its pixels off the visible ``floor`` (H, W) bool that lie
        low enough. Pixels without a finite depth add nothing."""
        rays = camera.image_rays()
        depth = np.asarray(view.depth_m, dtype=float).ravel()
        hits = np.asarray(camera.position_m, dtype=float) + rays * depth[:, None]
        flat_floor = np.asarray(floor, dtype=bool).ravel()
        solid = ~flat_floor & np.isfinite(depth) & (hits[:, 2] <= self.config.max_height_m)
        r, c, inside = self.cells(hits[solid, :2])
        self.obstacle[r[inside], c[inside]] = True
        self._cost = self._blocked = None

    def blocked(self) -> np.ndarray:
        """(rows, cols) bool: seen obstacle cells grown by ``inflate_m`` (do not modify)."""
        if self._blocked is None:
            radius = int(np.ceil(self.config.inflate_m / self.config.cell_m))
            if radius == 0 or not self.obstacle.any():
                self._blocked = self.obstacle.copy()
            else:
                yy, xx = np.mgrid[-radius : radius + 1, -radius : radius + 1]
                disc = np.hypot(yy, xx) * self.config.cell_m <= self.config.inflate_m + 1e-9
                self._blocked = binary_dilation(self.obstacle, structure=disc)
        return self._blocked

    def cost_grid(self) -> np.ndarray:
        """(rows, cols) cost-to-go to the goal in metres (inf where the seen obstacles cut a cell off)."""
        if self._cost is None:
            costs = np.where(self.blocked(), np.inf, self.config.cell_m)
            gr, gc, _ = self.cells(self.goal_m[None])
            costs[gr[0], gc[0]] = self.config.cell_m
            cum, _ = MCP_Geometric(costs, fully_connected=True).find_costs([(int(gr[0]), int(gc[0]))])
            self._cost = np.where(np.isfinite(cum), cum, np.inf)
        return self._cost

    def cost_to_go_m(self, points_m: np.ndarray, free_radius_m: float = 0.0) -> np.ndarray:
        """(N,) cost-to-go of (N, 2) points, metres (inf outside the map or where cut off from the goal).

        Args:
            points_m: (N, 2) floor points.
            free_radius_m: a point's cost is the smallest within this radius of its cell (the drone's own
                position may lie inside an inflated obstacle mark).
        """
        grid = self.cost_grid()
        k = int(np.ceil(free_radius_m / self.config.cell_m))
        if k > 0:
            grid = minimum_filter(grid, size=2 * k + 1, mode="nearest")
        r, c, inside = self.cells(points_m)
        out = np.where(inside, grid[r, c], np.inf)
        # the cell centre is up to half a diagonal from the point: the goal's own cell costs 0
        return np.where(np.isfinite(out), np.maximum(out - self.config.cell_m, 0.0), np.inf)

    def goal_in_sight(self, points_m: np.ndarray) -> np.ndarray:
        """(N,) bool: no inflated seen obstacle lies on the straight segment from each point to the goal
        (sampled every half cell; the segment's first ``inflate_m`` is ignored: a point may stand next to an
        obstacle)."""
        p = np.asarray(points_m, dtype=float).reshape(-1, 2)
        if len(p) == 0 or not self.obstacle.any():
            return np.ones(len(p), dtype=bool)
        d = self.goal_m - p
        length = np.hypot(d[:, 0], d[:, 1])
        step = 0.5 * self.config.cell_m
        s = np.arange(self.config.inflate_m, max(float(length.max()), self.config.inflate_m) + step, step)
        frac = np.clip(s[None, :] / np.maximum(length[:, None], 1e-9), 0.0, 1.0)
        samples = p[:, None, :] + frac[..., None] * d[:, None, :]
        r, c, inside = self.cells(samples.reshape(-1, 2))
        hit = (self.blocked()[r, c] & inside).reshape(len(p), -1)
        return ~np.any(hit, axis=1)

    def cost_to_goal_m(self, points_m: np.ndarray, free_radius_m: float = 0.0) -> np.ndarray:
        """(N,) cost-to-go of (N, 2) points, metres: the straight-line distance where the goal is in sight
        (:meth:`goal_in_sight`), else the grid cost-to-go (:meth:`cost_to_go_m`)."""
        p = np.asarray(points_m, dtype=float).reshape(-1, 2)
        straight = np.hypot(*(p - self.goal_m).T)
        sight = self.goal_in_sight(p)
        if sight.all():
            return straight
        return np.where(sight, straight, self.cost_to_go_m(p, free_radius_m))

    def heading_point_m(self, here_m: np.ndarray, lookahead_m: float) -> np.ndarray:
        """Where the drone should look from ``here_m``: the goal when no seen obstacle stands on the straight
        line to it (or it is within ``lookahead_m``), else the cell within ``lookahead_m`` of the drone with the
        smallest cost-to-go (the goal again when none there reaches it)."""
        here = np.asarray(here_m, dtype=float)
        if float(np.hypot(*(self.goal_m - here))) <= lookahead_m or self.goal_in_sight(here[None])[0]:
            return self.goal_m.copy()
        grid = self.cost_grid()
        rows, cols = np.mgrid[0 : self.shape[0], 0 : self.shape[1]]
        centres = self.origin_m + np.stack([cols, rows], axis=-1) * self.config.cell_m
        near = np.hypot(*(centres - here).transpose(2, 0, 1)) <= lookahead_m
        near &= np.isfinite(grid)
        if not near.any():
            return self.goal_m.copy()
        # least cost-to-go, ties to the farthest from the drone (the cells at the lookahead radius)
        score = np.where(near, grid, np.inf)
        best = np.unravel_index(int(np.argmin(score)), grid.shape)
        return centres[best]
