"""Top-view rendering of a scenario and its occupancy grid, through any :class:`Camera`.

Shapes are drawn from signed distances with one-pixel anti-aliasing: coverage = clip(0.5 - sd / pixel_size, 0, 1).
Each pixel is mapped to the floor through the camera, so the same code renders orthographic, pinhole and
homography views, and the occupancy grid matches the image pixel for pixel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from impedance_diffusion.world.augment import AugmentConfig, apply_photometric
from impedance_diffusion.world.camera import Camera, local_metres_per_pixel, pixel_grid
from impedance_diffusion.world.geometry import Disc, OrientedBox, union_signed_distance_m
from impedance_diffusion.world.palette import CLASS_COLOURS_RGB, FLOOR_RGB, SKIN_RGB, pick
from impedance_diffusion.world.scenario import Obstacle, Scenario


@dataclass(frozen=True)
class _Layer:
    primitives: tuple
    colour_rgb: np.ndarray


def _obstacle_layers(
    obstacle: Obstacle, t_s: float, rng: np.random.Generator | None, index: int
) -> list[_Layer]:
    """Drawable layers of one obstacle, bottom first: footprint in the class colour plus class-typical details."""
    colour = (
        np.asarray(obstacle.color_rgb, dtype=float)
        if obstacle.color_rgb is not None
        else pick(rng, CLASS_COLOURS_RGB[obstacle.kind], index)
    )
    x, y = obstacle.position_at(t_s)
    c, s = np.cos(obstacle.yaw_rad), np.sin(obstacle.yaw_rad)
    layers = [_Layer(obstacle.footprint(t_s), colour)]
    if obstacle.kind == "human":
        layers.append(_Layer((Disc(x, y, 0.45 * obstacle.radius_m),), pick(rng, SKIN_RGB, index)))
    elif obstacle.kind == "chair":
        hl, hw = obstacle.length_m / 2, obstacle.width_m / 2
        back = 0.18 * hl
        bx, by = x - (hl - back) * c, y - (hl - back) * s
        layers.append(_Layer((OrientedBox(bx, by, back, hw, obstacle.yaw_rad),), 0.6 * colour))
    elif obstacle.kind == "trolley":
        hl, hw = obstacle.length_m / 2, obstacle.width_m / 2
        layers.append(_Layer((OrientedBox(x, y, 0.8 * hl, 0.75 * hw, obstacle.yaw_rad),), 0.5 * colour + 110))
        layers.append(
            _Layer(
                (OrientedBox(x + (hl - 0.03) * c, y + (hl - 0.03) * s, 0.03, hw, obstacle.yaw_rad),),
                0.55 * colour,
            )
        )
    elif obstacle.kind == "gate":
        posts = obstacle.gate_post_centres_m(t_s)
        mid = posts.mean(axis=0)
        half = float(np.hypot(*(posts[0] - posts[1]))) / 2
        bar = OrientedBox(float(mid[0]), float(mid[1]), 0.02, half, obstacle.yaw_rad)
        layers.insert(0, _Layer((bar,), 0.7 * colour + 70))
    return layers


def render_topview(
    scenario: Scenario,
    camera: Camera,
    *,
    t_s: float = 0.0,
    rng: np.random.Generator | None = None,
    augment: AugmentConfig | None = None,
) -> np.ndarray:
    """Render the scenario as seen by ``camera``.

    Args:
        scenario: the scene.
        camera: maps pixels to floor metres; its size is the image size.
        t_s: time at which moving obstacles are drawn.
        rng: colour choice and augmentation randomness; ``None`` gives the fixed first colour of each class.
        augment: photometric augmentation (lighting, shadows, blur, noise, floor texture); ``None`` for none.

    Returns:
        (H, W, 3) uint8 RGB image.
    """
    h, w = camera.height_px, camera.width_px
    floor_m = camera.pixels_to_metres(pixel_grid(w, h))
    px_m = local_metres_per_pixel(camera).ravel()
    floor = pick(rng, FLOOR_RGB)
    image = np.broadcast_to(floor, (h * w, 3)).copy()
    inside = scenario.arena.contains(floor_m)
    image[~inside] = 0.55 * floor
    if augment is not None and rng is not None and augment.floor_texture_prob > rng.random():
        image = image + _floor_texture(floor_m, rng)[:, None]
    layers = [layer for i, o in enumerate(scenario.obstacles) for layer in _obstacle_layers(o, t_s, rng, i)]
    if augment is not None and rng is not None and augment.shadow_prob > rng.random():
        offset = rng.uniform(-1, 1, size=2) * augment.shadow_offset_m
        shadow_sd = union_signed_distance_m(scenario.footprint(t_s), floor_m - offset)
        alpha = np.clip(0.5 - shadow_sd / (2 * px_m), 0.0, 1.0) * augment.shadow_strength
        image *= (1 - alpha)[:, None]
    for layer in layers:
        sd = union_signed_distance_m(layer.primitives, floor_m)
        alpha = np.clip(0.5 - sd / px_m, 0.0, 1.0)[:, None]
        image = image * (1 - alpha) + layer.colour_rgb * alpha
    image = image.reshape(h, w, 3)
    if augment is not None and rng is not None:
        image = apply_photometric(image, augment, rng)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def _floor_texture(floor_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(N,) brightness offsets: tile grout lines at a random tile size."""
    tile_m = rng.uniform(0.3, 0.8)
    phase = rng.uniform(0, tile_m, size=2)
    fx = np.abs(((floor_m[:, 0] + phase[0]) / tile_m) % 1.0 - 0.5)
    fy = np.abs(((floor_m[:, 1] + phase[1]) / tile_m) % 1.0 - 0.5)
    line = (np.maximum(fx, fy) > 0.47).astype(float)
    return -rng.uniform(6, 18) * line


def occupancy_grid(
    scenario: Scenario,
    camera: Camera,
    inflate_m: float = 0.0,
    *,
    t_s: float = 0.0,
    person_margin_m: float = 0.0,
) -> np.ndarray:
    """(H, W) bool: True where the pixel's floor point is within ``inflate_m`` of an obstacle or off the arena.

    A pixel counts as blocked when any part of it may touch the inflated obstacle: its centre's clearance is
    below ``inflate_m`` plus half the pixel size. People and unrecognised obstacles (``keeps_person_margin``)
    are inflated by the larger of ``inflate_m`` and ``person_margin_m`` (metres, drone centre to footprint).
    """
    h, w = camera.height_px, camera.width_px
    floor_m = camera.pixels_to_metres(pixel_grid(w, h))
    px_m = local_metres_per_pixel(camera).ravel()
    personal = tuple(p for o in scenario.obstacles if o.keeps_person_margin for p in o.footprint(t_s))
    if person_margin_m > inflate_m and personal:
        others = tuple(p for o in scenario.obstacles if not o.keeps_person_margin for p in o.footprint(t_s))
        blocked = union_signed_distance_m(others, floor_m) < inflate_m + 0.5 * px_m
        blocked |= union_signed_distance_m(personal, floor_m) < person_margin_m + 0.5 * px_m
    else:
        blocked = union_signed_distance_m(scenario.footprint(t_s), floor_m) < inflate_m + 0.5 * px_m
    blocked |= ~scenario.arena.contains(floor_m)
    return blocked.reshape(h, w)
