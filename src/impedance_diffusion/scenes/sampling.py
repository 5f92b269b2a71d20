"""Shared helpers of the procedural scene generators: obstacle sampling and start/goal selection."""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import label

from impedance_diffusion.world import class_sizes as sizes
from impedance_diffusion.world.camera import OrthoTopCamera
from impedance_diffusion.world.render import occupancy_grid
from impedance_diffusion.world.scenario import Motion, Obstacle, Scenario
from impedance_diffusion.world.scenario_camera import scenario_camera

OBSTACLE_CLASSES: tuple[str, ...] = ("cylinder", "chair", "trolley", "gate", "human")


def random_obstacle(
    kind: str, name: str, centre_m: tuple[float, float], rng: np.random.Generator
) -> Obstacle:
    """One obstacle of ``kind`` at ``centre_m``, random orientation, size drawn from its class's range.

    The ranges are :mod:`impedance_diffusion.world.class_sizes`'s.
    """
    yaw = float(rng.uniform(-math.pi, math.pi))
    x, y = centre_m
    if kind == "cylinder":
        return Obstacle(name, kind, x, y, radius_m=float(rng.uniform(*sizes.CYLINDER_RADIUS_M)), height_m=2.0)
    if kind == "human":
        return Obstacle(
            name, kind, x, y, yaw_rad=yaw, radius_m=float(rng.uniform(*sizes.HUMAN_RADIUS_M)), height_m=1.75
        )
    if kind == "chair":
        side = float(rng.uniform(*sizes.CHAIR_SIDE_M))
        return Obstacle(
            name,
            kind,
            x,
            y,
            yaw_rad=yaw,
            length_m=side,
            width_m=side * float(rng.uniform(*sizes.CHAIR_ASPECT)),
            height_m=0.9,
        )
    if kind == "trolley":
        return Obstacle(
            name,
            kind,
            x,
            y,
            yaw_rad=yaw,
            length_m=float(rng.uniform(*sizes.TROLLEY_LENGTH_M)),
            width_m=float(rng.uniform(*sizes.TROLLEY_WIDTH_M)),
            height_m=1.0,
        )
    if kind == "gate":
        return Obstacle(
            name,
            kind,
            x,
            y,
            yaw_rad=yaw,
            opening_m=float(rng.uniform(*sizes.GATE_OPENING_M)),
            post_radius_m=float(rng.uniform(*sizes.GATE_POST_RADIUS_M)),
            height_m=1.6,
        )
    raise ValueError(f"unknown obstacle class {kind!r}")


def walking_motion(
    centre_m: tuple[float, float], extent_m: float, margin_m: float, rng: np.random.Generator
) -> Motion:
    """A walk from ``centre_m`` to a random point and (looping) back, inside ``[margin, extent - margin]^2``."""
    for _ in range(20):
        angle = rng.uniform(0, 2 * math.pi)
        dist = rng.uniform(0.6, 1.5)
        tx, ty = centre_m[0] + dist * math.cos(angle), centre_m[1] + dist * math.sin(angle)
        if margin_m <= tx <= extent_m - margin_m and margin_m <= ty <= extent_m - margin_m:
            break
    else:
        tx, ty = centre_m
    return Motion(
        ((float(tx), float(ty)),), speed_m_s=float(rng.uniform(0.2, 0.6)), loop=bool(rng.random() < 0.7)
    )


def free_components(
    scenario: Scenario, resolution_px: int, inflate_m: float
) -> tuple[np.ndarray, OrthoTopCamera]:
    """Label free space (4-connected, which is exactly what 8-connected A* without corner cutting can reach)."""
    camera = scenario_camera(scenario, resolution_px)
    blocked = occupancy_grid(scenario, camera, inflate_m)
    labels, _ = label(~blocked)
    return labels, camera


def sample_start_goal(
    scenario: Scenario,
    rng: np.random.Generator,
    *,
    min_distance_m: float,
    clearance_m: float = 0.15,
    inflate_m: float = 0.10,
    resolution_px: int = 64,
    tries: int = 200,
) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """Draw a start and goal in free space, in one connected free region, at least ``min_distance_m`` apart.

    Returns None when no valid pair was found within ``tries`` draws.
    """
    labels, camera = free_components(scenario, resolution_px, inflate_m)
    width, height = scenario.arena.width_m, scenario.arena.height_m
    margin = max(clearance_m, 0.2)

    def draw() -> tuple[float, float] | None:
        for _ in range(50):
            p = (float(rng.uniform(margin, width - margin)), float(rng.uniform(margin, height - margin)))
            if scenario.clearance_m(np.array([p]))[0] >= clearance_m:
                return p
        return None

    def region(p: tuple[float, float]) -> int:
        u, v = np.rint(camera.metres_to_pixels(np.array([p]))[0]).astype(int)
        return int(labels[np.clip(v, 0, resolution_px - 1), np.clip(u, 0, resolution_px - 1)])

    for _ in range(tries):
        start, goal = draw(), draw()
        if start is None or goal is None or math.dist(start, goal) < min_distance_m:
            continue
        r = region(start)
        if r != 0 and r == region(goal):
            return start, goal
    return None
