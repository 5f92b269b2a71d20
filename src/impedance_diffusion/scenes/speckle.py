"""SLAM-map-like clutter: scattered occupied specks and short broken wall fragments, as a lidar map shows."""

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
class SpeckleConfig:
    """Attributes:
    speck_density: (min, max) share of cells that are isolated specks.
    fragments: (min, max) short wall fragments (lines of 3-15 cells, with dropped cells).
    """

    speck_density: tuple[float, float] = (0.005, 0.03)
    fragments: tuple[int, int] = (3, 12)

    def __post_init__(self) -> None:
        if not 0 <= self.speck_density[0] <= self.speck_density[1] <= 0.1:
            raise field_error(
                "SpeckleConfig", "speck_density", self.speck_density, "need 0 <= min <= max <= 0.1"
            )


def speckle_lattice(rng: np.random.Generator, config: SpeckleConfig = SpeckleConfig()) -> np.ndarray:
    """(64, 64) bool: specks plus broken wall fragments."""
    n = LATTICE_CELLS
    blocked = rng.random((n, n)) < float(rng.uniform(*config.speck_density))
    for _ in range(int(rng.integers(config.fragments[0], config.fragments[1] + 1))):
        length = int(rng.integers(3, 16))
        r, c = int(rng.integers(n)), int(rng.integers(n))
        horizontal = rng.random() < 0.5
        keep = rng.random(length) > 0.15  # lidar drop-outs
        for i in np.flatnonzero(keep):
            rr, cc = (r, c + i) if horizontal else (r + i, c)
            if rr < n and cc < n:
                blocked[rr, cc] = True
    return blocked


def generate_speckle_scene(
    rng: np.random.Generator,
    config: SpeckleConfig = SpeckleConfig(),
    inflate_m: float = 0.10,
    name: str = "speckle",
) -> Scenario | None:
    """A speckle-clutter scene with start and goal in one free region, or None: retry."""
    cell = lattice_cell_m(rng, inflate_m)
    blocked = speckle_lattice(rng, config)
    pair = pick_start_goal(planning_free(blocked), rng, 0.4 * LATTICE_CELLS)
    if pair is None:
        return None
    return lattice_scenario(name, blocked, cell, *pair)
