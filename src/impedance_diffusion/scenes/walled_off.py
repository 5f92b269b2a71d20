"""Walled-off goals: the goal inside a closed ring of walls, so no path exists (the label: no trajectory).

The model learns to leave a gap in the trajectory channel where no path exists, rather than draw a line
through a wall.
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
class WalledOffConfig:
    """Attributes:
    ring_cells: (min, max) outer side of the closed ring round the goal, cells.
    thickness_cells: (min, max) ring thickness, cells.
    """

    ring_cells: tuple[int, int] = (10, 24)
    thickness_cells: tuple[int, int] = (1, 2)

    def __post_init__(self) -> None:
        if not 8 <= self.ring_cells[0] <= self.ring_cells[1] <= 40:
            raise field_error("WalledOffConfig", "ring_cells", self.ring_cells, "need 8 <= min <= max <= 40")


def walled_off_lattice(
    rng: np.random.Generator, config: WalledOffConfig = WalledOffConfig()
) -> tuple[np.ndarray, np.ndarray]:
    """``(blocked, inside)``: a closed rectangular ring and the cells it encloses."""
    n = LATTICE_CELLS
    h, w = (int(rng.integers(config.ring_cells[0], config.ring_cells[1] + 1)) for _ in range(2))
    t = int(rng.integers(config.thickness_cells[0], config.thickness_cells[1] + 1))
    r0, c0 = int(rng.integers(2, n - 2 - h)), int(rng.integers(2, n - 2 - w))
    blocked = np.zeros((n, n), bool)
    blocked[r0 : r0 + h, c0 : c0 + w] = True
    blocked[r0 + t : r0 + h - t, c0 + t : c0 + w - t] = False
    inside = np.zeros((n, n), bool)
    inside[r0 + t : r0 + h - t, c0 + t : c0 + w - t] = True
    return blocked, inside


def generate_walled_off_scene(
    rng: np.random.Generator,
    config: WalledOffConfig = WalledOffConfig(),
    inflate_m: float = 0.10,
    name: str = "walled_off",
) -> Scenario | None:
    """A scene whose goal is enclosed (unreachable from the start), or None: retry."""
    cell = lattice_cell_m(rng, inflate_m)
    blocked, inside = walled_off_lattice(rng, config)
    free = planning_free(blocked)
    a, b = pick_start_goal(free & ~inside, rng, 0), pick_start_goal(free & inside, rng, 0)
    if a is None or b is None:
        return None
    return lattice_scenario(name, blocked, cell, a[0], b[0])
