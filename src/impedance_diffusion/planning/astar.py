"""A* and Dijkstra on 8-connected occupancy grids.

Grid convention: ``occupied`` is an (H, W) array, True (or non-zero) where a cell is blocked. Cells are
addressed as ``(row, col)``. Moves go to the 8 neighbours; an orthogonal move costs 1, a diagonal move
``sqrt(2)``, and a diagonal move is allowed only when both orthogonal cells it passes between are free (no
corner cutting). This is the convention behind the MovingAI benchmark's ``optimal_length``; the
``corner_cutting=True`` option reproduces the TransPath data set's cost-to-go maps instead.

The search runs in plain Python over flat index lists of a grid padded with one blocked border cell, so no
bounds checks are needed in the inner loop. Ties in ``f`` are broken towards the smaller heuristic (deeper
node), then the smaller flat index, so results are deterministic.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from heapq import heappop, heappush

import numpy as np

from impedance_diffusion.errors import ConfigError, InputError, field_error, short_repr
from impedance_diffusion.planning.base import Plan

logger = logging.getLogger(__name__)

SQRT2 = math.sqrt(2.0)
_OCTILE_K = SQRT2 - 2.0  # octile(dr, dc) = dr + dc + (sqrt(2) - 2) * min(dr, dc)


@dataclass(frozen=True, eq=False)
class GridPath:
    """An 8-connected path on a grid.

    Attributes:
        cells_rc: (N, 2) int64 array of ``(row, col)`` cells from start to goal, both included (read-only).
        cost: path cost in cells (orthogonal move 1, diagonal move sqrt(2)).
        num_expanded: number of nodes the search expanded (a measure of the work done).
    """

    cells_rc: np.ndarray
    cost: float
    num_expanded: int = 0

    @property
    def num_cells(self) -> int:
        """Number of cells on the path, start and goal included."""
        return int(self.cells_rc.shape[0])


def octile_distance(a_rc: tuple[int, int], b_rc: tuple[int, int]) -> float:
    """Octile distance in cells between two cells: the exact cost on an obstacle-free 8-connected grid."""
    dr = abs(int(a_rc[0]) - int(b_rc[0]))
    dc = abs(int(a_rc[1]) - int(b_rc[1]))
    return dr + dc + _OCTILE_K * min(dr, dc)


def validate_occupancy(occupied: np.ndarray) -> np.ndarray:
    """Check an occupancy grid and return it as a C-contiguous (H, W) bool array.

    Args:
        occupied: (H, W) bool or integer array; True / non-zero = blocked.

    Raises:
        InputError: if it is not a non-empty 2-D bool or integer array.
    """
    occ = np.asarray(occupied)
    if occ.ndim != 2 or occ.shape[0] == 0 or occ.shape[1] == 0:
        raise InputError(f"occupancy grid must be a non-empty (H, W) array, got shape {occ.shape}")
    if occ.dtype != np.bool_ and not np.issubdtype(occ.dtype, np.integer):
        raise InputError(f"occupancy grid must be bool or integer (True = blocked), got dtype {occ.dtype}")
    return np.ascontiguousarray(occ != 0)


def _validate_cell(occ: np.ndarray, cell_rc: object, name: str) -> tuple[int, int]:
    """Check that ``cell_rc`` is an integer ``(row, col)`` inside the grid and on a free cell."""
    try:
        r_raw, c_raw = cell_rc  # type: ignore[misc]
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a (row, col) pair, got {short_repr(cell_rc)}") from None
    if not all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in (r_raw, c_raw)):
        raise InputError(f"{name} must hold integers (row, col), got {short_repr(cell_rc)}")
    r, c = int(r_raw), int(c_raw)
    h, w = occ.shape
    if not (0 <= r < h and 0 <= c < w):
        raise InputError(f"{name} = {(r, c)} is outside the {h}x{w} grid (rows 0..{h - 1}, cols 0..{w - 1})")
    if occ[r, c]:
        raise InputError(f"{name} = {(r, c)} is on a blocked cell")
    return r, c


def _padded_free(occ: np.ndarray) -> tuple[list[bool], int]:
    """Free flags of the grid padded by one blocked cell on every side, flattened; and the padded width."""
    h, w = occ.shape
    free = np.zeros((h + 2, w + 2), dtype=bool)
    free[1:-1, 1:-1] = ~occ
    return free.ravel().tolist(), w + 2


def _moves(wp: int) -> tuple[tuple[int, ...], tuple[tuple[int, int, int], ...]]:
    """Orthogonal offsets (cost 1) and diagonal moves ``(offset, orth_a, orth_b)`` for padded width ``wp``.

    ``orth_a`` / ``orth_b`` index the orthogonal moves whose cells must be free for the diagonal move.
    """
    orth = (-wp, wp, -1, 1)  # up, down, left, right
    diag = ((-wp - 1, 0, 2), (-wp + 1, 0, 3), (wp - 1, 1, 2), (wp + 1, 1, 3))
    return orth, diag


def astar_grid(
    occupied: np.ndarray,
    start_rc: tuple[int, int],
    goal_rc: tuple[int, int],
    *,
    corner_cutting: bool = False,
) -> GridPath | None:
    """Shortest 8-connected path, by A* with the octile heuristic (admissible and consistent).

    Args:
        occupied: (H, W) bool or integer array; True / non-zero = blocked.
        start_rc: start cell ``(row, col)``.
        goal_rc: goal cell ``(row, col)``.
        corner_cutting: if True, a diagonal move needs only its target cell free (the convention of the
            TransPath data set); the default False needs both orthogonal cells free (MovingAI's convention).

    Returns:
        The optimal path, or None when the goal cannot be reached from the start.

    Raises:
        InputError: if the grid is malformed, or start / goal are outside it or on a blocked cell.
    """
    occ = validate_occupancy(occupied)
    sr, sc = _validate_cell(occ, start_rc, "start_rc")
    gr, gc = _validate_cell(occ, goal_rc, "goal_rc")
    if (sr, sc) == (gr, gc):
        return GridPath(_readonly(np.array([[sr, sc]], dtype=np.int64)), 0.0, 0)

    free, wp = _padded_free(occ)
    n_total = len(free)
    start = (sr + 1) * wp + sc + 1
    goal = (gr + 1) * wp + gc + 1
    g_row, g_col = gr + 1, gc + 1
    orth, diag = _moves(wp)
    k = _OCTILE_K
    inf = math.inf

    g = [inf] * n_total
    parent = [-1] * n_total
    closed = bytearray(n_total)
    g[start] = 0.0
    h0 = octile_distance((sr, sc), (gr, gc))
    heap: list[tuple[float, float, int]] = [(h0, h0, start)]
    expanded = 0
    orth_free = [False, False, False, False]

    while heap:
        _, _, n = heappop(heap)
        if closed[n]:
            continue
        if n == goal:
            break
        closed[n] = 1
        expanded += 1
        gn = g[n]
        for i in range(4):
            m = n + orth[i]
            fm = free[m]
            orth_free[i] = fm
            if fm and not closed[m]:
                gm = gn + 1.0
                if gm < g[m]:
                    g[m] = gm
                    parent[m] = n
                    r, c = divmod(m, wp)
                    dr = r - g_row if r > g_row else g_row - r
                    dc = c - g_col if c > g_col else g_col - c
                    hm = dr + dc + k * (dr if dr < dc else dc)
                    heappush(heap, (gm + hm, hm, m))
        for d, a, b in diag:
            if corner_cutting or (orth_free[a] and orth_free[b]):
                m = n + d
                if free[m] and not closed[m]:
                    gm = gn + SQRT2
                    if gm < g[m]:
                        g[m] = gm
                        parent[m] = n
                        r, c = divmod(m, wp)
                        dr = r - g_row if r > g_row else g_row - r
                        dc = c - g_col if c > g_col else g_col - c
                        hm = dr + dc + k * (dr if dr < dc else dc)
                        heappush(heap, (gm + hm, hm, m))
    else:
        logger.debug("A*: goal %s unreachable from %s (%d nodes expanded)", (gr, gc), (sr, sc), expanded)
        return None

    flat = [goal]
    while flat[-1] != start:
        flat.append(parent[flat[-1]])
    flat.reverse()
    rows, cols = np.divmod(np.asarray(flat, dtype=np.int64), wp)
    cells = np.stack([rows - 1, cols - 1], axis=1)
    return GridPath(_readonly(cells), float(g[goal]), expanded)


def cost_to_go_grid(
    occupied: np.ndarray, goal_rc: tuple[int, int], *, corner_cutting: bool = False
) -> np.ndarray:
    """Exact cost (in cells) from every cell to ``goal_rc`` under the same moves as :func:`astar_grid`.

    Runs Dijkstra from the goal; moves are symmetric, so cost-from-goal equals cost-to-goal.

    Args:
        occupied: (H, W) bool or integer array; True / non-zero = blocked.
        goal_rc: goal cell ``(row, col)``.
        corner_cutting: as in :func:`astar_grid`.

    Returns:
        (H, W) float64 array; ``inf`` on blocked cells and on cells that cannot reach the goal.
    """
    occ = validate_occupancy(occupied)
    gr, gc = _validate_cell(occ, goal_rc, "goal_rc")
    free, wp = _padded_free(occ)
    n_total = len(free)
    orth, diag = _moves(wp)
    dist = [math.inf] * n_total
    closed = bytearray(n_total)
    goal = (gr + 1) * wp + gc + 1
    dist[goal] = 0.0
    heap: list[tuple[float, int]] = [(0.0, goal)]
    orth_free = [False, False, False, False]
    while heap:
        dn, n = heappop(heap)
        if closed[n]:
            continue
        closed[n] = 1
        for i in range(4):
            m = n + orth[i]
            fm = free[m]
            orth_free[i] = fm
            if fm and not closed[m] and dn + 1.0 < dist[m]:
                dist[m] = dn + 1.0
                heappush(heap, (dn + 1.0, m))
        for d, a, b in diag:
            if corner_cutting or (orth_free[a] and orth_free[b]):
                m = n + d
                if free[m] and not closed[m] and dn + SQRT2 < dist[m]:
                    dist[m] = dn + SQRT2
                    heappush(heap, (dn + SQRT2, m))
    h, w = occ.shape
    return np.asarray(dist, dtype=np.float64).reshape(h + 2, wp)[1:-1, 1:-1].copy()


def cells_rc_to_px(cells_rc: np.ndarray) -> np.ndarray:
    """Convert (N, 2) ``(row, col)`` cells to (N, 2) float pixel coordinates ``(u, v)`` = (col, row)."""
    cells = np.asarray(cells_rc)
    if cells.ndim != 2 or cells.shape[1] != 2:
        raise InputError(f"cells_rc must have shape (N, 2), got {cells.shape}")
    return cells[:, ::-1].astype(np.float64)


def px_to_cell_rc(point_px: tuple[float, float], name: str = "point_px") -> tuple[int, int]:
    """Snap a pixel ``(u, v)`` to the nearest cell ``(row, col)``; halves round up (towards +inf)."""
    try:
        u, v = (float(x) for x in point_px)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a (u, v) pair of numbers, got {short_repr(point_px)}") from None
    if not (math.isfinite(u) and math.isfinite(v)):
        raise InputError(f"{name} must be finite, got {short_repr(point_px)}")
    return int(math.floor(v + 0.5)), int(math.floor(u + 0.5))


PixelsToMetres = Callable[[np.ndarray], np.ndarray]


class AStarPlanner:
    """Exact grid planner: A* over an occupancy grid, producing a :class:`Plan`.

    Args:
        occupancy_fn: optional callable turning an RGB uint8 image (H, W, 3) into an (H, W) bool occupancy
            grid (True = blocked); needed only by :meth:`plan`.
        pixels_to_metres: optional callable mapping (N, 2) pixels ``(u, v)`` to (N, 2) metres ``(x, y)``;
            used when a call does not pass its own.
    """

    name = "astar"

    def __init__(
        self,
        occupancy_fn: Callable[[np.ndarray], np.ndarray] | None = None,
        pixels_to_metres: PixelsToMetres | None = None,
    ) -> None:
        if occupancy_fn is not None and not callable(occupancy_fn):
            raise field_error("AStarPlanner", "occupancy_fn", occupancy_fn, "must be callable or None")
        if pixels_to_metres is not None and not callable(pixels_to_metres):
            raise field_error(
                "AStarPlanner", "pixels_to_metres", pixels_to_metres, "must be callable or None"
            )
        self._occupancy_fn = occupancy_fn
        self._pixels_to_metres = pixels_to_metres

    def plan(self, image: np.ndarray, start_px: tuple[float, float], goal_px: tuple[float, float]) -> Plan:
        """Plan on an RGB image, using the ``occupancy_fn`` given at construction.

        Raises:
            ConfigError: if the planner was built without ``occupancy_fn``.
            InputError: as :meth:`plan_on_grid`, and when no path exists.
        """
        if self._occupancy_fn is None:
            raise ConfigError(
                "AStarPlanner: field 'occupancy_fn' = None: plan() needs it; use plan_on_grid() with a grid"
            )
        return self.plan_on_grid(self._occupancy_fn(image), start_px, goal_px)

    def plan_on_grid(
        self,
        occupied: np.ndarray,
        start_px: tuple[float, float],
        goal_px: tuple[float, float],
        pixels_to_metres: PixelsToMetres | None = None,
    ) -> Plan:
        """Plan from ``start_px`` to ``goal_px`` (``(u, v)`` pixels, snapped to the nearest cell).

        Args:
            occupied: (H, W) bool occupancy grid, True = blocked; one cell per pixel.
            start_px: start ``(u, v)`` in pixels.
            goal_px: goal ``(u, v)`` in pixels.
            pixels_to_metres: optional (N, 2) -> (N, 2) pixel-to-metre map; defaults to the constructor's.

        Returns:
            A Plan with ``path_px`` the cell centres ``(u, v)`` from start to goal, ``path_m`` mapped by
            ``pixels_to_metres`` (None without one), ``confidence`` 1 and ``info["cost_px"]`` the path cost.

        Raises:
            InputError: if start / goal snap to a cell outside the grid or on a blocked cell, or if the goal
                cannot be reached.
        """
        t0 = time.perf_counter()
        start_rc = px_to_cell_rc(start_px, "start_px")
        goal_rc = px_to_cell_rc(goal_px, "goal_px")
        path = astar_grid(occupied, start_rc, goal_rc)
        if path is None:
            raise InputError(
                f"no path on the grid from start_px {tuple(start_px)} to goal_px {tuple(goal_px)}"
            )
        path_px = cells_rc_to_px(path.cells_rc)
        to_m = pixels_to_metres if pixels_to_metres is not None else self._pixels_to_metres
        path_m = None
        if to_m is not None:
            path_m = np.asarray(to_m(path_px), dtype=np.float64)
            if path_m.shape != path_px.shape:
                raise InputError(f"pixels_to_metres returned shape {path_m.shape}, expected {path_px.shape}")
        inference_ms = (time.perf_counter() - t0) * 1e3
        return Plan(
            path_px=path_px,
            path_m=path_m,
            planner=self.name,
            inference_ms=inference_ms,
            confidence=1.0,
            info={"cost_px": path.cost, "num_cells": path.num_cells, "num_expanded": path.num_expanded},
        )


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a
