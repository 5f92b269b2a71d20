"""Scenes drawn on a cell lattice: one image pixel per cell, occupied cells turned into wall boxes.

The hard-scene generators (long walls, corridors, rooms with one door, mazes, speckle clutter, walled-off
goals) design a (N, N) occupancy lattice and turn it into a :class:`Scenario` whose ``wall`` boxes cover the
occupied cells exactly (merged along rows), so the renderer, the occupancy grid and A* see the lattice.

Cell size: :func:`lattice_cell_m` draws it so that the planning inflation (``inflate_m``, by default the
dataset's 0.10 m) blocks exactly :data:`INFLATION_CELLS` cell next to every wall in the 64-px planning grid:
a free width of ``w`` cells in the planning grid is ``w + 2 * INFLATION_CELLS`` cells drawn.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import binary_dilation, label

from impedance_diffusion.errors import ConfigError, short_repr
from impedance_diffusion.world.scenario import Arena, Obstacle, Scenario, SwarmSettings

LATTICE_CELLS = 64
#: Cells the planning inflation blocks beside a wall, for cell sizes drawn by :func:`lattice_cell_m`.
INFLATION_CELLS = 1
_CELL_RATIO = (1.1, 1.25)  # cell size / inflate_m: inflation covers 0.8-0.9 of a cell, so exactly one cell


def lattice_cell_m(rng: np.random.Generator, inflate_m: float = 0.10) -> float:
    """A cell size (metres) for which ``inflate_m`` blocks exactly one cell beside a wall."""
    if not inflate_m > 0:
        raise ConfigError(f"lattice: field 'inflate_m' = {short_repr(inflate_m)}: must be > 0")
    return float(rng.uniform(*_CELL_RATIO)) * inflate_m


def walls_from_lattice(blocked: np.ndarray, cell_m: float) -> tuple[Obstacle, ...]:
    """``wall`` boxes covering the True cells of ``blocked`` (rows = y, columns = x), merged along rows.

    Row ``r`` of the lattice is the image row ``r`` (top), which is ``y = (N - r - 0.5) * cell_m``.
    """
    n_rows = blocked.shape[0]
    walls = []
    for r in range(n_rows):
        row = np.concatenate([[False], blocked[r], [False]])
        edges = np.flatnonzero(row[1:] != row[:-1])
        for c0, c1 in zip(edges[::2], edges[1::2], strict=True):
            walls.append(
                Obstacle(
                    f"wall_{len(walls)}",
                    "wall",
                    (c0 + c1) / 2 * cell_m,
                    (n_rows - r - 0.5) * cell_m,
                    length_m=(c1 - c0) * cell_m,
                    width_m=cell_m,
                    height_m=2.5,
                )
            )
    return tuple(walls)


def cell_centre_m(rc: tuple[int, int], cell_m: float, n_rows: int = LATTICE_CELLS) -> tuple[float, float]:
    """Floor point (x, y) metres of the centre of lattice cell (row, column)."""
    return (rc[1] + 0.5) * cell_m, (n_rows - rc[0] - 0.5) * cell_m


def planning_free(blocked: np.ndarray) -> np.ndarray:
    """Free cells of the planning grid: the lattice's free cells minus the inflation beside walls."""
    grow = binary_dilation(blocked, structure=np.ones((3, 3), bool), iterations=INFLATION_CELLS)
    return ~grow


def pick_start_goal(
    free: np.ndarray,
    rng: np.random.Generator,
    min_cells: float,
    *,
    same_region: bool = True,
    tries: int = 200,
) -> tuple[tuple[int, int], tuple[int, int]] | None:
    """Two free cells at least ``min_cells`` apart, in one 4-connected region (or two different ones)."""
    labels, _ = label(free)
    cells = np.argwhere(free)
    if len(cells) < 2:
        return None
    for _ in range(tries):
        a, b = cells[rng.integers(len(cells), size=2)]
        if np.hypot(*(a - b)) < min_cells:
            continue
        if (labels[tuple(a)] == labels[tuple(b)]) == same_region:
            return (int(a[0]), int(a[1])), (int(b[0]), int(b[1]))
    return None


def lattice_scenario(
    name: str, blocked: np.ndarray, cell_m: float, start_rc: tuple[int, int], goal_rc: tuple[int, int]
) -> Scenario:
    """The scenario of a lattice and a start/goal pair of cells."""
    side = blocked.shape[0] * cell_m
    return Scenario(
        name,
        Arena(side, side, 1.0),
        walls_from_lattice(blocked, cell_m),
        cell_centre_m(start_rc, cell_m, blocked.shape[0]),
        cell_centre_m(goal_rc, cell_m, blocked.shape[0]),
        SwarmSettings(),
    )
