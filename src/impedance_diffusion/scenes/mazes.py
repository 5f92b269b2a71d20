"""Mazes of several passage widths: a perfect maze (recursive backtracker) on a coarse grid, scaled up.

Every passage has the same free width in the planning grid (``passage_px``, drawn ``+ 2 * INFLATION_CELLS``);
walls are ``wall_cells`` thick. Start and goal are far-apart cells of the maze, so the path winds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from impedance_diffusion.errors import field_error
from impedance_diffusion.scenes.lattice import (
    INFLATION_CELLS,
    LATTICE_CELLS,
    lattice_cell_m,
    lattice_scenario,
    pick_start_goal,
    planning_free,
)
from impedance_diffusion.world.scenario import Scenario


@dataclass(frozen=True)
class MazeConfig:
    """Attributes:
    passage_px: free widths to choose from, planning-grid pixels.
    wall_cells: (min, max) wall thickness, cells.
    """

    passage_px: tuple[int, ...] = (2, 3, 4, 6)
    wall_cells: tuple[int, int] = (1, 2)

    def __post_init__(self) -> None:
        if not self.passage_px or not all(1 <= int(p) <= 10 for p in self.passage_px):
            raise field_error("MazeConfig", "passage_px", self.passage_px, "need widths in [1, 10]")


def maze_lattice(rng: np.random.Generator, passage_px: int, wall_cells: int) -> np.ndarray:
    """(64, 64) bool: a perfect maze whose passages are ``passage_px + 2`` cells drawn, walls ``wall_cells``."""
    n = LATTICE_CELLS
    pitch = passage_px + 2 * INFLATION_CELLS + wall_cells
    k = max(2, (n - wall_cells) // pitch)
    blocked = np.ones((n, n), bool)
    open_w = pitch - wall_cells

    def cell_slice(i: int) -> slice:
        return slice(wall_cells + i * pitch, wall_cells + i * pitch + open_w)

    seen = np.zeros((k, k), bool)
    stack = [(int(rng.integers(k)), int(rng.integers(k)))]
    seen[stack[0]] = True
    blocked[cell_slice(stack[0][0]), cell_slice(stack[0][1])] = False
    while stack:
        i, j = stack[-1]
        options = [
            (i + di, j + dj)
            for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
            if 0 <= i + di < k and 0 <= j + dj < k and not seen[i + di, j + dj]
        ]
        if not options:
            stack.pop()
            continue
        ni, nj = options[int(rng.integers(len(options)))]
        seen[ni, nj] = True
        blocked[cell_slice(ni), cell_slice(nj)] = False
        rows = slice(
            min(cell_slice(i).start, cell_slice(ni).start), max(cell_slice(i).stop, cell_slice(ni).stop)
        )
        cols = slice(
            min(cell_slice(j).start, cell_slice(nj).start), max(cell_slice(j).stop, cell_slice(nj).stop)
        )
        blocked[rows, cols] = False  # knock down the wall between the two cells
        stack.append((ni, nj))
    return blocked


def generate_maze_scene(
    rng: np.random.Generator,
    config: MazeConfig = MazeConfig(),
    inflate_m: float = 0.10,
    name: str = "maze",
    passage_px: int | None = None,
) -> Scenario | None:
    """A maze scene (``passage_px`` overrides the drawn width), or None: retry."""
    cell = lattice_cell_m(rng, inflate_m)
    width = (
        int(config.passage_px[int(rng.integers(len(config.passage_px)))])
        if passage_px is None
        else passage_px
    )
    wall = int(rng.integers(config.wall_cells[0], config.wall_cells[1] + 1))
    blocked = maze_lattice(rng, width, wall)
    pair = pick_start_goal(planning_free(blocked), rng, 0.5 * LATTICE_CELLS)
    if pair is None:
        return None
    return lattice_scenario(name, blocked, cell, *pair)
