"""Arenas like the paper's experiments: 1 to 6 obstacles of the five classes in an open square room."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from impedance_diffusion.errors import ConfigError, short_repr
from impedance_diffusion.scenes.sampling import (
    OBSTACLE_CLASSES,
    free_components,
    random_obstacle,
    sample_start_goal,
    walking_motion,
)
from impedance_diffusion.world.scenario import Arena, Obstacle, Scenario, SwarmSettings


@dataclass(frozen=True)
class ArenaSceneConfig:
    """Ranges of the arena generator.

    Attributes:
        side_m: (min, max) side of the square arena.
        num_obstacles: (min, max) number of obstacles, inclusive.
        class_weights: sampling weights of cylinder, chair, trolley, gate, human.
        on_route_fraction: share of obstacles placed near the straight start-goal segment (so they matter).
        walking_prob: probability that a human walks.
        min_start_goal_m: minimum straight-line distance between start and goal.
    """

    side_m: tuple[float, float] = (3.0, 5.0)
    num_obstacles: tuple[int, int] = (1, 6)
    class_weights: tuple[float, float, float, float, float] = (0.3, 0.2, 0.15, 0.15, 0.2)
    on_route_fraction: float = 0.6
    walking_prob: float = 0.3
    min_start_goal_m: float = 1.8

    def __post_init__(self) -> None:
        lo, hi = self.side_m
        if not (0 < lo <= hi):
            raise ConfigError(
                f"ArenaSceneConfig: field 'side_m' = {short_repr(self.side_m)}: need 0 < min <= max"
            )
        lo_n, hi_n = self.num_obstacles
        if not (0 <= lo_n <= hi_n):
            raise ConfigError(
                f"ArenaSceneConfig: field 'num_obstacles' = {short_repr(self.num_obstacles)}: need 0 <= min <= max"
            )
        if (
            len(self.class_weights) != len(OBSTACLE_CLASSES)
            or min(self.class_weights) < 0
            or sum(self.class_weights) <= 0
        ):
            raise ConfigError(
                f"ArenaSceneConfig: field 'class_weights' = {short_repr(self.class_weights)}: need 5 weights >= 0"
            )
        if not 0 <= self.on_route_fraction <= 1:
            raise ConfigError(
                f"ArenaSceneConfig: field 'on_route_fraction' = {short_repr(self.on_route_fraction)}: need [0, 1]"
            )


def generate_arena_scene(
    rng: np.random.Generator, config: ArenaSceneConfig = ArenaSceneConfig(), name: str = "arena"
) -> Scenario | None:
    """One random arena scenario with a reachable start/goal pair, or None if this draw failed (retry)."""
    side = float(rng.uniform(*config.side_m))
    arena = Arena(side, side, 1.0)
    margin = 0.3
    min_dist = min(config.min_start_goal_m, 0.6 * side)
    for _ in range(50):
        anchor_a = rng.uniform(margin, side - margin, size=2)
        anchor_b = rng.uniform(margin, side - margin, size=2)
        if np.hypot(*(anchor_a - anchor_b)) >= min_dist:
            break
    n = int(rng.integers(config.num_obstacles[0], config.num_obstacles[1] + 1))
    weights = np.asarray(config.class_weights) / sum(config.class_weights)
    obstacles: list[Obstacle] = []
    for i in range(n):
        kind = str(rng.choice(OBSTACLE_CLASSES, p=weights))
        for _ in range(30):
            if rng.random() < config.on_route_fraction:
                t = rng.uniform(0.25, 0.75)
                centre = anchor_a + t * (anchor_b - anchor_a) + rng.normal(0, 0.25, size=2)
            else:
                centre = rng.uniform(margin, side - margin, size=2)
            obstacle = random_obstacle(kind, f"{kind}_{i}", (float(centre[0]), float(centre[1])), rng)
            if kind == "human" and rng.random() < config.walking_prob:
                obstacle = replace(
                    obstacle, motion=walking_motion((obstacle.x_m, obstacle.y_m), side, 0.4, rng)
                )
            if _fits(obstacle, obstacles, side) and _clear_of_points(obstacle, (anchor_a, anchor_b)):
                obstacles.append(obstacle)
                break
    start, goal = (float(anchor_a[0]), float(anchor_a[1])), (float(anchor_b[0]), float(anchor_b[1]))
    scenario = Scenario(name, arena, tuple(obstacles), start, goal, SwarmSettings())
    if math.dist(start, goal) >= min_dist and _connected(scenario):
        return scenario
    pair = sample_start_goal(scenario, rng, min_distance_m=min_dist)
    if pair is None:
        return None
    return Scenario(name, arena, tuple(obstacles), pair[0], pair[1], SwarmSettings())


def _connected(scenario: Scenario, clearance_m: float = 0.15) -> bool:
    """Start and goal are clear of obstacles and in the same free region."""
    if (scenario.clearance_m(np.array([scenario.start_m, scenario.goal_m])) < clearance_m).any():
        return False
    labels, camera = free_components(scenario, 64, 0.10)
    uv = np.clip(
        np.rint(camera.metres_to_pixels(np.array([scenario.start_m, scenario.goal_m]))).astype(int), 0, 63
    )
    a, b = labels[uv[0, 1], uv[0, 0]], labels[uv[1, 1], uv[1, 0]]
    return bool(a != 0 and a == b)


def _clear_of_points(obstacle: Obstacle, points_m, clearance_m: float = 0.3) -> bool:
    extent = obstacle.bounding_radius_m() + (1.6 if obstacle.motion is not None else 0.0)
    return all(
        math.dist((obstacle.x_m, obstacle.y_m), (float(p[0]), float(p[1]))) > extent + clearance_m
        for p in points_m
    )


def _fits(candidate: Obstacle, placed: list[Obstacle], side_m: float) -> bool:
    r = candidate.bounding_radius_m()
    if not (
        r + 0.05 <= candidate.x_m <= side_m - r - 0.05 and r + 0.05 <= candidate.y_m <= side_m - r - 0.05
    ):
        return False
    return all(
        math.dist((candidate.x_m, candidate.y_m), (o.x_m, o.y_m)) > r + o.bounding_radius_m() + 0.15
        for o in placed
    )
