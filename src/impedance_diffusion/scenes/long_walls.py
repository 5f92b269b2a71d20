"""Long walls that must be walked round: 1-3 walls across most of the arena, each with one end open.

Start and goal lie on opposite sides of the walls, so the straight line is blocked and the path detours
round an open end (the case that few-step samplers cut through).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from impedance_diffusion.errors import field_error
from impedance_diffusion.scenes.lattice import (
    LATTICE_CELLS,
    lattice_cell_m,
    lattice_scenario,
    pick_start_goal,
    planning_free,
)
from impedance_diffusion.world.scenario import Scenario


@dataclass(frozen=True)
class LongWallConfig:
    """Attributes:
    num_walls: (min, max) parallel walls.
    span: (min, max) share of the side each wall covers (from one edge; the other end is open).
    thickness_cells: (min, max) wall thickness, cells.
    """

    num_walls: tuple[int, int] = (1, 3)
    span: tuple[float, float] = (0.6, 0.9)
    thickness_cells: tuple[int, int] = (1, 3)

    def __post_init__(self) -> None:
        if not 1 <= self.num_walls[0] <= self.num_walls[1] <= 4:
            raise field_error("LongWallConfig", "num_walls", self.num_walls, "need 1 <= min <= max <= 4")
        if not 0.2 <= self.span[0] <= self.span[1] <= 0.95:
            raise field_error("LongWallConfig", "span", self.span, "need 0.2 <= min <= max <= 0.95")


def long_wall_lattice(rng: np.random.Generator, config: LongWallConfig = LongWallConfig()) -> np.ndarray:
    """(64, 64) bool lattice of parallel long walls (rows), alternately open at the left and right end."""
    n = LATTICE_CELLS
    blocked = np.zeros((n, n), bool)
    count = int(rng.integers(config.num_walls[0], config.num_walls[1] + 1))
    rows = np.linspace(0, n, count + 2)[1:-1] + rng.uniform(-3, 3, size=count)
    first_open_right = bool(rng.random() < 0.5)
    for i, r in enumerate(rows):
        t = int(rng.integers(config.thickness_cells[0], config.thickness_cells[1] + 1))
        length = int(round(float(rng.uniform(*config.span)) * n))
        r0 = int(np.clip(round(r), 4, n - 4 - t))
        if (i % 2 == 0) == first_open_right:
            blocked[r0 : r0 + t, :length] = True
        else:
            blocked[r0 : r0 + t, n - length :] = True
    return blocked


def generate_long_wall_scene(
    rng: np.random.Generator,
    config: LongWallConfig = LongWallConfig(),
    inflate_m: float = 0.10,
    name: str = "long_walls",
) -> Scenario | None:
    """A long-wall scene with start above the first wall and goal below the last (or None: retry)."""
    cell = lattice_cell_m(rng, inflate_m)
    blocked = long_wall_lattice(rng, config)
    free = planning_free(blocked)
    walls = np.flatnonzero(blocked.any(axis=1))
    top, bottom = free.copy(), free.copy()
    top[walls[0] :] = False
    bottom[: walls[-1] + 1] = False
    pair_a, pair_b = pick_start_goal(top, rng, 0), pick_start_goal(bottom, rng, 0)
    if pair_a is None or pair_b is None:
        return None
    start, goal = pair_a[0], pair_b[0]
    if rng.random() < 0.5:
        start, goal = goal, start
    return lattice_scenario(name, blocked, cell, start, goal)
