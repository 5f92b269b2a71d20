"""Synthetic training data of the obstacle detector, rendered on the fly from the scene generators.

Each sample is a procedural scene (mostly paper-style arenas, some floor plans whose walls the detector must
learn to ignore), rendered top-down through a slightly jittered orthographic camera with photometric
augmentation, sometimes with random obstacle colours (so shapes, not palette colours, carry the class) and
sometimes rendered at a multiple of the size and reduced with PIL's bilinear filter (as the reader does with
large inputs). The ground-truth centre of an obstacle is its position at ``t = 0`` (a gate's: the midpoint
between its posts), projected through the camera that made the image.

Batches are a pure function of ``(seed, step)``, so a resumed run sees exactly the data an unbroken run saw.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import torch
from PIL import Image

from impedance_diffusion.errors import field_error
from impedance_diffusion.perception.detector_model import DETECTOR_CLASSES
from impedance_diffusion.scenes.arena import ArenaSceneConfig, generate_arena_scene
from impedance_diffusion.scenes.floorplan import FloorPlanConfig, generate_floorplan_scene
from impedance_diffusion.world.augment import AugmentConfig, jitter_camera
from impedance_diffusion.world.camera import Camera, HomographyCamera
from impedance_diffusion.world.palette import FLOOR_RGB
from impedance_diffusion.world.render import render_topview
from impedance_diffusion.world.scenario import Scenario
from impedance_diffusion.world.scenario_camera import scenario_camera

_MIN_FLOOR_CONTRAST = (
    90.0  # random obstacle colours stay at least this far (RGB distance) from every floor colour
)


def _probability(source: str, name: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0.0 <= value <= 1.0:
        raise field_error(source, name, value, "must be a probability in [0, 1]")


@dataclass(frozen=True)
class DetectorDataConfig:
    """What the synthetic detector images look like.

    Attributes:
        image_size_px: side of the square images, pixels.
        arena: generator ranges of the paper-style arenas (3-5 m square: 2.3-3.9 cm per pixel at 128 px).
        floorplan: generator ranges of the floor plans (walls are background for the detector).
        floorplan_fraction: share of floor-plan scenes.
        augment: photometric and perspective augmentation ranges.
        augment_prob: share of augmented images (the rest are clean renders through the exact camera).
        random_colour_prob: per obstacle, probability of a uniformly random colour instead of the palette.
        supersample_prob: share of images rendered at ``supersample_factor`` x the size and reduced.
        supersample_factor: the integer render scale of those images.
    """

    image_size_px: int = 128
    arena: ArenaSceneConfig = field(default_factory=lambda: ArenaSceneConfig(side_m=(3.0, 5.0)))
    floorplan: FloorPlanConfig = field(default_factory=lambda: FloorPlanConfig(side_m=(4.0, 6.0)))
    floorplan_fraction: float = 0.15
    augment: AugmentConfig = field(default_factory=lambda: AugmentConfig(perspective_px=2.0))
    augment_prob: float = 0.9
    random_colour_prob: float = 0.3
    supersample_prob: float = 0.1
    supersample_factor: int = 2

    def __post_init__(self) -> None:
        src = "DetectorDataConfig"
        size = self.image_size_px
        if isinstance(size, bool) or not isinstance(size, int) or size < 8:
            raise field_error(src, "image_size_px", size, "must be an integer >= 8")
        for name in ("floorplan_fraction", "augment_prob", "random_colour_prob", "supersample_prob"):
            _probability(src, name, getattr(self, name))
        factor = self.supersample_factor
        if isinstance(factor, bool) or not isinstance(factor, int) or not 1 <= factor <= 8:
            raise field_error(src, "supersample_factor", factor, "must be an integer in [1, 8]")

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (nested configs become mappings)."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class DetectorSample:
    """One rendered image and its ground truth.

    Attributes:
        image: (S, S, 3) uint8 RGB.
        class_ids: (N,) int64 index into :data:`DETECTOR_CLASSES` (walls are not listed).
        centres_px: (N, 2) float64 ``(u, v)`` centres in the image's pixels.
        centres_m: (N, 2) float64 ``(x, y)`` centres on the floor, metres.
        radii_px: (N,) float64 bounding radius of each obstacle in pixels (sets the heatmap spread).
        camera: maps the image's pixels to floor metres.
        scenario: the rendered scene.
    """

    image: np.ndarray
    class_ids: np.ndarray
    centres_px: np.ndarray
    centres_m: np.ndarray
    radii_px: np.ndarray
    camera: Camera
    scenario: Scenario


def _as_homography(camera: Camera) -> HomographyCamera:
    w, h = camera.width_px, camera.height_px
    corners_px = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]])
    return HomographyCamera.from_correspondences(corners_px, camera.pixels_to_metres(corners_px), w, h)


def _scaled(camera: Camera, factor: int) -> HomographyCamera:
    """The same view at ``factor`` x the pixel count: big pixel ``u' = factor u + (factor - 1) / 2``."""
    h = np.asarray(_as_homography(camera).matrix)
    shift = (factor - 1) / 2
    scale = np.array([[factor, 0.0, shift], [0.0, factor, shift], [0.0, 0.0, 1.0]])
    m = scale @ h
    m = m / m[2, 2]
    return HomographyCamera(
        tuple(tuple(float(c) for c in row) for row in m), camera.width_px * factor, camera.height_px * factor
    )


def _random_colour(rng: np.random.Generator) -> tuple[int, int, int]:
    floors = np.asarray(FLOOR_RGB, dtype=float)
    for _ in range(50):
        colour = rng.integers(0, 256, size=3)
        if np.min(np.linalg.norm(floors - colour, axis=1)) >= _MIN_FLOOR_CONTRAST:
            break
    else:
        colour = rng.integers(0, 120, size=3)
    return (int(colour[0]), int(colour[1]), int(colour[2]))


def generate_scene(rng: np.random.Generator, config: DetectorDataConfig) -> Scenario:
    """One arena or floor-plan scene (retries until a generator succeeds)."""
    use_floorplan = rng.random() < config.floorplan_fraction
    for _ in range(100):
        scene = (
            generate_floorplan_scene(rng, config.floorplan)
            if use_floorplan
            else generate_arena_scene(rng, config.arena)
        )
        if scene is not None:
            return scene
    raise RuntimeError("the scene generator failed 100 times in a row")  # pragma: no cover


def ground_truth(scenario: Scenario, camera: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Ground truth of the non-wall obstacles.

    Returns:
        Class ids (N,), centres in pixels (N, 2) and in metres (N, 2), bounding radii in pixels (N,).
    """
    items = [
        (DETECTOR_CLASSES.index(o.kind), o.position_at(0.0), o.bounding_radius_m())
        for o in scenario.obstacles
        if o.kind in DETECTOR_CLASSES
    ]
    if not items:
        empty = np.zeros((0, 2))
        return np.zeros(0, dtype=np.int64), empty, empty.copy(), np.zeros(0)
    class_ids = np.array([c for c, _, _ in items], dtype=np.int64)
    centres_m = np.array([p for _, p, _ in items], dtype=np.float64)
    centres_px = camera.metres_to_pixels(centres_m)
    edge_px = camera.metres_to_pixels(centres_m + np.array([[r, 0.0] for _, _, r in items]))
    radii_px = np.linalg.norm(edge_px - centres_px, axis=1)
    return class_ids, centres_px, centres_m, radii_px


def render_sample(
    rng: np.random.Generator, config: DetectorDataConfig, scenario: Scenario | None = None
) -> DetectorSample:
    """Render one training / evaluation sample.

    Args:
        rng: all randomness (scene, colours, camera jitter, augmentation).
        config: data settings.
        scenario: render this scene instead of a generated one.
    """
    if scenario is None:
        scenario = generate_scene(rng, config)
    if config.random_colour_prob > 0:
        obstacles = tuple(
            replace(o, color_rgb=_random_colour(rng)) if rng.random() < config.random_colour_prob else o
            for o in scenario.obstacles
        )
        scenario = replace(scenario, obstacles=obstacles)
    size = config.image_size_px
    camera: Camera = scenario_camera(scenario, size)
    augment = config.augment if rng.random() < config.augment_prob else None
    if augment is not None:
        camera = jitter_camera(camera, augment, rng)
    factor = config.supersample_factor if rng.random() < config.supersample_prob else 1
    if factor > 1:
        big = render_topview(scenario, _scaled(camera, factor), rng=rng, augment=augment)
        image = np.asarray(Image.fromarray(big).resize((size, size), Image.Resampling.BILINEAR))
    else:
        image = render_topview(scenario, camera, rng=rng, augment=augment)
    class_ids, centres_px, centres_m, radii_px = ground_truth(scenario, camera)
    return DetectorSample(image, class_ids, centres_px, centres_m, radii_px, camera, scenario)


def batch_rng(seed: int, step: int) -> np.random.Generator:
    """The generator of training batch ``step`` of a run seeded ``seed``."""
    return np.random.default_rng([int(seed), int(step)])


def render_batch(
    rng: np.random.Generator, config: DetectorDataConfig, batch_size: int
) -> list[DetectorSample]:
    """``batch_size`` samples drawn one after the other from ``rng``."""
    return [render_sample(rng, config) for _ in range(batch_size)]


def encode_targets(
    samples: list[DetectorSample],
    num_classes: int,
    output_stride: int,
    sigma_scale: float = 1.0 / 3.0,
    min_sigma_cells: float = 0.7,
) -> dict[str, torch.Tensor]:
    """Network inputs and CenterNet targets of a list of samples.

    The heatmap of class ``c`` is the maximum over that class's obstacles of a Gaussian centred on the cell
    nearest the centre (value exactly 1 there) with standard deviation
    ``max(min_sigma_cells, sigma_scale * radius_px / output_stride)`` cells. Offsets ``q - cell`` are
    supervised in the 3 x 3 cells around each centre, so a peak one cell off still decodes to the centre.

    Returns:
        ``images`` (B, 3, S, S) float in [0, 1]; ``heat`` (B, C, h, w); ``offset`` (B, 2, h, w);
        ``offset_mask`` (B, 1, h, w) 1 where the offset is supervised; ``num_objects`` (B,).
    """
    size = samples[0].image.shape[0]
    h = w = size // output_stride
    batch = len(samples)
    heat = np.zeros((batch, num_classes, h, w), dtype=np.float32)
    offset = np.zeros((batch, 2, h, w), dtype=np.float32)
    mask = np.zeros((batch, 1, h, w), dtype=np.float32)
    best = np.full((batch, h, w), np.inf)  # distance of the supervising centre, nearest wins
    rows, cols = np.mgrid[0:h, 0:w]
    for b, sample in enumerate(samples):
        for cls, (u, v), r_px in zip(sample.class_ids, sample.centres_px, sample.radii_px, strict=True):
            qu, qv = (u + 0.5) / output_stride - 0.5, (v + 0.5) / output_stride - 0.5
            iu, iv = int(round(qu)), int(round(qv))
            if not (0 <= iu < w and 0 <= iv < h):
                continue
            sigma = max(min_sigma_cells, sigma_scale * float(r_px) / output_stride)
            g = np.exp(-((cols - iu) ** 2 + (rows - iv) ** 2) / (2 * sigma**2))
            np.maximum(heat[b, cls], g, out=heat[b, cls])
            heat[b, cls, iv, iu] = 1.0
            for dv in (-1, 0, 1):
                for du in (-1, 0, 1):
                    cu, cv = iu + du, iv + dv
                    dist = math.hypot(qu - cu, qv - cv)
                    if 0 <= cu < w and 0 <= cv < h and dist < best[b, cv, cu]:
                        best[b, cv, cu] = dist
                        offset[b, :, cv, cu] = (qu - cu, qv - cv)
                        mask[b, 0, cv, cu] = 1.0
    images = np.stack([s.image for s in samples]).astype(np.float32) / 255.0
    return {
        "images": torch.from_numpy(images).permute(0, 3, 1, 2).contiguous(),
        "heat": torch.from_numpy(heat),
        "offset": torch.from_numpy(offset),
        "offset_mask": torch.from_numpy(mask),
        "num_objects": torch.tensor([len(s.class_ids) for s in samples], dtype=torch.float32),
    }
