"""A room with one door: start inside a walled room, goal outside (or the other way round)."""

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
class OneDoorRoomConfig:
    """Attributes:
    room_cells: (min, max) side of the room, cells.
    door_px: (min, max) free width of the door in the planning grid, pixels.
    """

    room_cells: tuple[int, int] = (18, 36)
    door_px: tuple[int, int] = (2, 6)

    def __post_init__(self) -> None:
        if not 10 <= self.room_cells[0] <= self.room_cells[1] <= 48:
            raise field_error(
                "OneDoorRoomConfig", "room_cells", self.room_cells, "need 10 <= min <= max <= 48"
            )
        if not 1 <= self.door_px[0] <= self.door_px[1] <= 8:
            raise field_error("OneDoorRoomConfig", "door_px", self.door_px, "need 1 <= min <= max <= 8")


def one_door_room_lattice(
    rng: np.random.Generator, config: OneDoorRoomConfig = OneDoorRoomConfig()
) -> tuple[np.ndarray, np.ndarray]:
    """``(blocked, inside)``: a 1-cell-thick room wall with one door on a random side, and the room's interior."""
    n = LATTICE_CELLS
    h, w = (int(rng.integers(config.room_cells[0], config.room_cells[1] + 1)) for _ in range(2))
    r0, c0 = int(rng.integers(4, n - 4 - h)), int(rng.integers(4, n - 4 - w))
    r1, c1 = r0 + h - 1, c0 + w - 1
    blocked = np.zeros((n, n), bool)
    blocked[r0, c0 : c1 + 1] = blocked[r1, c0 : c1 + 1] = True
    blocked[r0 : r1 + 1, c0] = blocked[r0 : r1 + 1, c1] = True
    door = int(rng.integers(config.door_px[0], config.door_px[1] + 1)) + 2 * INFLATION_CELLS
    side = int(rng.integers(4))
    if side < 2:
        at = int(rng.integers(c0 + 2, c1 - 1 - door))
        blocked[r0 if side == 0 else r1, at : at + door] = False
    else:
        at = int(rng.integers(r0 + 2, r1 - 1 - door))
        blocked[at : at + door, c0 if side == 2 else c1] = False
    inside = np.zeros((n, n), bool)
    inside[r0 + 1 : r1, c0 + 1 : c1] = True
    return blocked, inside


def generate_one_door_room_scene(
    rng: np.random.Generator,
    config: OneDoorRoomConfig = OneDoorRoomConfig(),
    inflate_m: float = 0.10,
    name: str = "one_door_room",
) -> Scenario | None:
    """A one-door room scene, start inside and goal outside (swapped half the time), or None: retry."""
    cell = lattice_cell_m(rng, inflate_m)
    blocked, inside = one_door_room_lattice(rng, config)
    free = planning_free(blocked)
    a, b = pick_start_goal(free & inside, rng, 0), pick_start_goal(free & ~inside, rng, 0)
    if a is None or b is None:
        return None
    start, goal = (a[0], b[0]) if rng.random() < 0.5 else (b[0], a[0])
    return lattice_scenario(name, blocked, cell, start, goal)
