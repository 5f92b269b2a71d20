"""Indoor floor plans in the spirit of ProcTHOR houses: rooms split by walls with doors, furniture inside.

A square house is split recursively (binary space partition) into rooms; every dividing wall gets one door
opening, so all rooms connect. Furniture-like obstacles (chairs, trolleys, pillars) stand against walls and
inside rooms; people stand or walk in rooms. Paths between rooms must go through doors, which teaches long
horizons.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from impedance_diffusion.errors import ConfigError, short_repr
from impedance_diffusion.scenes.sampling import random_obstacle, sample_start_goal
from impedance_diffusion.world.scenario import Arena, Obstacle, Scenario, SwarmSettings


@dataclass(frozen=True)
class FloorPlanConfig:
    """Ranges of the floor-plan generator.

    Attributes:
        side_m: (min, max) side of the square house.
        min_room_m: rooms are not split below this side length.
        max_depth: maximum recursion depth of the partition (2 -> up to 4 rooms).
        wall_thickness_m: (min, max) wall thickness.
        door_width_m: (min, max) door opening.
        furniture_per_room: (min, max) obstacles per room.
        min_start_goal_m: minimum straight-line distance between start and goal.
    """

    side_m: tuple[float, float] = (5.0, 8.0)
    min_room_m: float = 2.0
    max_depth: int = 2
    wall_thickness_m: tuple[float, float] = (0.15, 0.25)
    door_width_m: tuple[float, float] = (0.9, 1.3)
    furniture_per_room: tuple[int, int] = (0, 2)
    min_start_goal_m: float = 2.5

    def __post_init__(self) -> None:
        if not 0 < self.side_m[0] <= self.side_m[1]:
            raise ConfigError(
                f"FloorPlanConfig: field 'side_m' = {short_repr(self.side_m)}: need 0 < min <= max"
            )
        if self.min_room_m <= 0:
            raise ConfigError(
                f"FloorPlanConfig: field 'min_room_m' = {short_repr(self.min_room_m)}: must be > 0"
            )
        if self.max_depth < 0:
            raise ConfigError(
                f"FloorPlanConfig: field 'max_depth' = {short_repr(self.max_depth)}: must be >= 0"
            )


@dataclass(frozen=True)
class _Room:
    x0: float
    y0: float
    x1: float
    y1: float


def _split(
    room: _Room,
    depth: int,
    config: FloorPlanConfig,
    rng: np.random.Generator,
    walls: list[tuple[float, float, float, float, float]],
    rooms: list[_Room],
    thickness: float,
) -> None:
    """Recursively split ``room``; record walls as (cx, cy, length, width, yaw) and leaf rooms."""
    w, h = room.x1 - room.x0, room.y1 - room.y0
    can_x, can_y = w >= 2 * config.min_room_m, h >= 2 * config.min_room_m
    if depth >= config.max_depth or not (can_x or can_y) or (depth > 0 and rng.random() < 0.2):
        rooms.append(room)
        return
    vertical = can_x and (not can_y or (w > h) or (w == h and rng.random() < 0.5))
    if vertical:
        cut = float(rng.uniform(room.x0 + config.min_room_m, room.x1 - config.min_room_m))
        _wall_with_door(walls, cut, room.y0, cut, room.y1, config, rng, thickness)
        _split(_Room(room.x0, room.y0, cut, room.y1), depth + 1, config, rng, walls, rooms, thickness)
        _split(_Room(cut, room.y0, room.x1, room.y1), depth + 1, config, rng, walls, rooms, thickness)
    else:
        cut = float(rng.uniform(room.y0 + config.min_room_m, room.y1 - config.min_room_m))
        _wall_with_door(walls, room.x0, cut, room.x1, cut, config, rng, thickness)
        _split(_Room(room.x0, room.y0, room.x1, cut), depth + 1, config, rng, walls, rooms, thickness)
        _split(_Room(room.x0, cut, room.x1, room.y1), depth + 1, config, rng, walls, rooms, thickness)


def _wall_with_door(
    walls: list,
    xa: float,
    ya: float,
    xb: float,
    yb: float,
    config: FloorPlanConfig,
    rng: np.random.Generator,
    thickness: float,
) -> None:
    """A straight wall from a to b with one door opening, as up to two wall segments."""
    length = math.dist((xa, ya), (xb, yb))
    door = float(rng.uniform(*config.door_width_m))
    door = min(door, length - 0.4)
    start = float(rng.uniform(0.2, length - door - 0.2))
    ux, uy = (xb - xa) / length, (yb - ya) / length
    yaw = math.atan2(uy, ux)
    for s0, s1 in ((0.0, start), (start + door, length)):
        if s1 - s0 > 0.05:
            mid = (s0 + s1) / 2
            walls.append((xa + ux * mid, ya + uy * mid, s1 - s0, thickness, yaw))


def generate_floorplan_scene(
    rng: np.random.Generator, config: FloorPlanConfig = FloorPlanConfig(), name: str = "floorplan"
) -> Scenario | None:
    """One random floor plan with a reachable start/goal pair, or None if this draw failed (retry)."""
    side = float(rng.uniform(*config.side_m))
    thickness = float(rng.uniform(*config.wall_thickness_m))
    walls: list[tuple[float, float, float, float, float]] = []
    rooms: list[_Room] = []
    _split(_Room(0.0, 0.0, side, side), 0, config, rng, walls, rooms, thickness)
    obstacles: list[Obstacle] = [
        Obstacle(f"wall_{i}", "wall", cx, cy, yaw_rad=yaw, length_m=length, width_m=width, height_m=2.5)
        for i, (cx, cy, length, width, yaw) in enumerate(walls)
    ]
    for r, room in enumerate(rooms):
        count = int(rng.integers(config.furniture_per_room[0], config.furniture_per_room[1] + 1))
        for k in range(count):
            kind = str(rng.choice(("chair", "trolley", "cylinder", "human"), p=(0.35, 0.3, 0.2, 0.15)))
            for _ in range(20):
                against_wall = kind in ("chair", "trolley") and rng.random() < 0.5
                cx, cy = _furniture_position(room, against_wall, rng)
                candidate = random_obstacle(kind, f"{kind}_{r}_{k}", (cx, cy), rng)
                if _clear_of(candidate, obstacles, side):
                    obstacles.append(candidate)
                    break
    scenario = Scenario(
        name, Arena(side, side, 1.0), tuple(obstacles), (0.0, 0.0), (0.0, 0.0), SwarmSettings()
    )
    pair = sample_start_goal(scenario, rng, min_distance_m=min(config.min_start_goal_m, 0.6 * side))
    if pair is None:
        return None
    return Scenario(name, scenario.arena, scenario.obstacles, pair[0], pair[1], SwarmSettings())


def _furniture_position(room: _Room, against_wall: bool, rng: np.random.Generator) -> tuple[float, float]:
    inset = 0.55
    if against_wall:
        side = int(rng.integers(4))
        if side == 0:
            return float(rng.uniform(room.x0 + inset, room.x1 - inset)), room.y0 + inset
        if side == 1:
            return float(rng.uniform(room.x0 + inset, room.x1 - inset)), room.y1 - inset
        if side == 2:
            return room.x0 + inset, float(rng.uniform(room.y0 + inset, room.y1 - inset))
        return room.x1 - inset, float(rng.uniform(room.y0 + inset, room.y1 - inset))
    return (
        float(rng.uniform(room.x0 + inset, room.x1 - inset)),
        float(rng.uniform(room.y0 + inset, room.y1 - inset)),
    )


def _clear_of(candidate: Obstacle, placed: list[Obstacle], side_m: float) -> bool:
    r = candidate.bounding_radius_m()
    if not (r <= candidate.x_m <= side_m - r and r <= candidate.y_m <= side_m - r):
        return False
    centre = np.array([[candidate.x_m, candidate.y_m]])
    return all(float(o.signed_distance_m(centre)[0]) > r + 0.3 for o in placed)
