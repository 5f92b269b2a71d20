"""Map-style renders: a scene drawn like an occupancy map (dark occupied cells on a light floor).

Mixed with the arena-style renders in training so the planner also reads SLAM / grid-map images. Drawn
from the same signed distances as :func:`~impedance_diffusion.world.render.render_topview` (one-pixel
anti-aliasing), in grey levels with a little noise; outside the arena is mid-grey (unknown).
"""

from __future__ import annotations

import numpy as np

from impedance_diffusion.world.camera import Camera, local_metres_per_pixel, pixel_grid
from impedance_diffusion.world.geometry import union_signed_distance_m
from impedance_diffusion.world.scenario import Scenario

FLOOR_GREY = (205.0, 250.0)
OCCUPIED_GREY = (0.0, 60.0)
UNKNOWN_GREY = (110.0, 150.0)


def render_map_style(scenario: Scenario, camera: Camera, rng: np.random.Generator) -> np.ndarray:
    """(H, W, 3) uint8 grey image: occupied dark, free light, outside the arena mid-grey."""
    h, w = camera.height_px, camera.width_px
    floor_m = camera.pixels_to_metres(pixel_grid(w, h))
    px_m = local_metres_per_pixel(camera).ravel()
    floor, occupied, unknown = (float(rng.uniform(*g)) for g in (FLOOR_GREY, OCCUPIED_GREY, UNKNOWN_GREY))
    grey = np.full(h * w, floor)
    grey[~scenario.arena.contains(floor_m)] = unknown
    if scenario.obstacles:
        sd = union_signed_distance_m(scenario.footprint(0.0), floor_m)
        alpha = np.clip(0.5 - sd / px_m, 0.0, 1.0)
        grey = grey * (1 - alpha) + occupied * alpha
    grey = grey + rng.normal(0.0, float(rng.uniform(0.0, 6.0)), size=grey.shape)
    image = np.clip(np.rint(grey), 0, 255).astype(np.uint8).reshape(h, w)
    return np.repeat(image[..., None], 3, axis=2)
