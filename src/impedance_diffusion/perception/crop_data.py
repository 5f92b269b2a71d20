"""Floor windows around obstacles: the crop classifier's input, and its training data from photoreal renders.

A *floor window* is a square patch of the floor plane (``window_m`` per side, ``size_px`` pixels) centred on a
point, resampled from the camera's own image through the camera's floor mapping: the arena's top view around
one obstacle, centred on it (the shipped 1.5 m at 64 px is 2.3 cm a pixel, the detector's whole-arena view
2.3-3.9 cm). What stands there is seen as the camera sees it, leaning outward and with its side faces, which is
part of what tells a chair from a trolley.

Training crops are centred on each obstacle's base at ``t = 0`` moved by a random offset (perception centres a
window on a perceived footprint, which is off by a few centimetres); labels index :data:`CROP_CLASSES`.
"""

from __future__ import annotations

import logging
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy import ndimage

from impedance_diffusion.data.photoreal_data import iter_split, record_scenario
from impedance_diffusion.scenes.photoreal import PHOTOREAL_CLASSES
from impedance_diffusion.world.scenario import Obstacle, Scenario

logger = logging.getLogger(__name__)

#: The classes a crop is told apart into: the detector's five and ``unknown`` clutter.
CROP_CLASSES: tuple[str, ...] = PHOTOREAL_CLASSES


def floor_window(
    image: np.ndarray,
    camera,
    centre_m: tuple[float, float],
    window_m: float,
    size_px: int,
    supersample: int = 2,
) -> np.ndarray:
    """The (size_px, size_px, 3) uint8 floor window of ``image`` centred on ``centre_m``.

    Args:
        image: (H, W, 3) uint8 RGB of ``camera``.
        camera: maps floor points (metres, (N, 2)) to image pixels (``metres_to_pixels``).
        centre_m: the window's centre on the floor (x, y), metres.
        window_m: side of the window, metres (x grows to the right, y upwards, as in the arena's top view).
        size_px: side of the output, pixels.
        supersample: each output pixel averages ``supersample^2`` bilinear samples.

    Floor points the camera does not see take the nearest image pixel.
    """
    n = size_px * supersample
    offsets = (np.arange(n) + 0.5) / n * window_m - window_m / 2
    gx, gy = np.meshgrid(centre_m[0] + offsets, centre_m[1] - offsets)
    src = camera.metres_to_pixels(np.stack([gx.ravel(), gy.ravel()], axis=1))
    src = np.where(np.isfinite(src), src, -1.0)
    out = np.empty((n * n, 3))
    for ch in range(3):
        out[:, ch] = ndimage.map_coordinates(
            image[:, :, ch].astype(np.float32), [src[:, 1], src[:, 0]], order=1, mode="nearest"
        )
    out = out.reshape(size_px, supersample, size_px, supersample, 3).mean(axis=(1, 3))
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def load_photoreal_crops(
    split_dir: str | Path,
    window_m: float,
    size_px: int,
    seed: int,
    offset_sigma_m: float = 0.05,
    limit: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Floor windows (N, size_px, size_px, 3) uint8 of every obstacle of a photoreal split and labels (N,) int64.

    Args:
        split_dir: a split folder written by ``impdiff data generate --kind photoreal``.
        window_m, size_px: the windows (see :func:`floor_window`).
        seed: the centres' random offsets (the same seed gives the same crops).
        offset_sigma_m: standard deviation of each centre's offset per axis, metres (clipped at 2 sigma).
        limit: read at most this many frames.
    """
    rng = np.random.default_rng(seed)
    crops: list[np.ndarray] = []
    labels: list[int] = []
    for k, record in enumerate(iter_split(split_dir)):
        if limit is not None and k >= limit:
            break
        scenario = record_scenario(record.record, f"{split_dir}: {record.record['image']}")
        _add_obstacle_windows(
            crops, labels, record.image, record.camera, scenario, rng, window_m, size_px, offset_sigma_m
        )
    logger.info("%s: %d obstacle crops", split_dir, len(crops))
    return _stacked(crops, labels, size_px)


def _add_obstacle_windows(
    crops: list[np.ndarray],
    labels: list[int],
    image: np.ndarray,
    camera,
    scenario: Scenario,
    rng: np.random.Generator,
    window_m: float,
    size_px: int,
    offset_sigma_m: float,
) -> None:
    """Append a window around each obstacle of ``scenario`` of a crop class (its centre moved at random) and
    its label."""
    for obstacle in scenario.obstacles:
        if obstacle.kind not in CROP_CLASSES:
            continue
        x_m, y_m = obstacle.position_at(0.0)
        dx, dy = np.clip(rng.normal(0.0, offset_sigma_m, 2), -2 * offset_sigma_m, 2 * offset_sigma_m)
        crops.append(floor_window(image, camera, (x_m + dx, y_m + dy), window_m, size_px))
        labels.append(CROP_CLASSES.index(obstacle.kind))


def _stacked(crops: list[np.ndarray], labels: list[int], size_px: int) -> tuple[np.ndarray, np.ndarray]:
    if not crops:
        return np.zeros((0, size_px, size_px, 3), dtype=np.uint8), np.zeros(0, dtype=np.int64)
    return np.stack(crops), np.asarray(labels, dtype=np.int64)


#: Flat-look clutter: boxes longer and wider than any class's footprint (a crate, a desk), metres.
FLAT_CLUTTER_LENGTH_M = (0.7, 1.6)
FLAT_CLUTTER_WIDTH_M = (0.66, 1.0)


def with_flat_clutter(scenario: Scenario, rng: np.random.Generator, count: int) -> Scenario:
    """``scenario`` with up to ``count`` ``unknown`` boxes too large for any class, each clear of the others by
    0.3 m (tried a few times each, skipped where there is no room)."""
    obstacles = list(scenario.obstacles)
    width_m, height_m = scenario.arena.width_m, scenario.arena.height_m
    for n in range(count):
        for _ in range(20):
            box = Obstacle(
                f"clutter_{n}",
                "unknown",
                float(rng.uniform(0.5, width_m - 0.5)),
                float(rng.uniform(0.5, height_m - 0.5)),
                yaw_rad=float(rng.uniform(0.0, np.pi)),
                length_m=float(rng.uniform(*FLAT_CLUTTER_LENGTH_M)),
                width_m=float(rng.uniform(*FLAT_CLUTTER_WIDTH_M)),
                height_m=0.8,
            )
            reach_m = box.bounding_radius_m() + 0.3
            if all(
                math.hypot(o.x_m - box.x_m, o.y_m - box.y_m) > reach_m + o.bounding_radius_m()
                for o in obstacles
            ):
                obstacles.append(box)
                break
    return replace(scenario, obstacles=tuple(obstacles))


def flat_look_crops(
    scenes: int,
    window_m: float,
    size_px: int,
    seed: int,
    offset_sigma_m: float = 0.05,
    render_px: int = 256,
    clutter_per_scene: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """Floor windows and labels of every obstacle of ``scenes`` flat-look renders (the package's own look:
    :func:`~impedance_diffusion.perception.detector_data.render_sample` at ``render_px`` per side), each scene
    with up to ``clutter_per_scene`` boxes too large for any class (``unknown``: in the flat look a crate differs
    from a trolley by its size alone)."""
    from impedance_diffusion.perception.detector_data import DetectorDataConfig, generate_scene, render_sample

    rng = np.random.default_rng(seed)
    config = DetectorDataConfig(image_size_px=render_px)
    crops: list[np.ndarray] = []
    labels: list[int] = []
    for _ in range(scenes):
        scenario = with_flat_clutter(generate_scene(rng, config), rng, clutter_per_scene)
        sample = render_sample(rng, config, scenario)
        _add_obstacle_windows(
            crops,
            labels,
            sample.image,
            sample.camera,
            sample.scenario,
            rng,
            window_m,
            size_px,
            offset_sigma_m,
        )
    return _stacked(crops, labels, size_px)
