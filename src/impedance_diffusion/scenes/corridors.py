"""Narrow corridors: the arena is solid except a Z- or L-shaped corridor of a chosen free width.

The width counts free cells of the 64-px planning grid (after the planning inflation), 2-6 px by default;
the drawn corridor is ``2 * INFLATION_CELLS`` cells wider. Start and goal are at the corridor's two ends.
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
)
from impedance_diffusion.world.scenario import Scenario


@dataclass(frozen=True)
class CorridorConfig:
    """Attributes:
    width_px: (min, max) free width of the corridor in the planning grid, pixels (cells).
    """

    width_px: tuple[int, int] = (2, 6)

    def __post_init__(self) -> None:
        if not 1 <= self.width_px[0] <= self.width_px[1] <= 12:
            raise field_error("CorridorConfig", "width_px", self.width_px, "need 1 <= min <= max <= 12")


@dataclass(frozen=True)
class CorridorLayout:
    """A corridor lattice: ``blocked`` (64, 64) bool, free ``width_px``, end cells, and the first leg's row span."""

    blocked: np.ndarray
    width_px: int
    start_rc: tuple[int, int]
    goal_rc: tuple[int, int]
    first_leg_rows: tuple[int, int]  # drawn free rows [r0, r1) of the first horizontal leg
    first_leg_cols: tuple[int, int]


def corridor_layout(rng: np.random.Generator, width_px: int) -> CorridorLayout:
    """A Z-shaped corridor (horizontal, vertical, horizontal legs) of free planning width ``width_px``."""
    n = LATTICE_CELLS
    drawn = width_px + 2 * INFLATION_CELLS
    blocked = np.ones((n, n), bool)
    margin = 2
    r_a = int(rng.integers(margin, n // 2 - drawn))
    r_b = int(rng.integers(n // 2, n - margin - drawn))
    c_turn = int(rng.integers(n // 3, 2 * n // 3 - drawn))
    c0, c1 = margin, n - margin
    blocked[r_a : r_a + drawn, c0 : c_turn + drawn] = False  # first leg
    blocked[r_a : r_b + drawn, c_turn : c_turn + drawn] = False  # vertical leg
    blocked[r_b : r_b + drawn, c_turn:c1] = False  # last leg
    mid = drawn // 2
    start = (r_a + mid, c0 + INFLATION_CELLS + width_px // 2)
    goal = (r_b + mid, c1 - 1 - INFLATION_CELLS - width_px // 2)
    if rng.random() < 0.5:
        start, goal = goal, start
    return CorridorLayout(blocked, width_px, start, goal, (r_a, r_a + drawn), (c0, c_turn))


def generate_corridor_scene(
    rng: np.random.Generator,
    config: CorridorConfig = CorridorConfig(),
    inflate_m: float = 0.10,
    name: str = "corridor",
    width_px: int | None = None,
) -> Scenario:
    """A corridor scene; ``width_px`` overrides the drawn width (for tests)."""
    cell = lattice_cell_m(rng, inflate_m)
    width = (
        int(rng.integers(config.width_px[0], config.width_px[1] + 1)) if width_px is None else int(width_px)
    )
    layout = corridor_layout(rng, width)
    return lattice_scenario(name, layout.blocked, cell, layout.start_rc, layout.goal_rc)
