"""The footprint step on floors that are not one flat colour: local floor model, lens rim, lean, markings, tiles."""

from __future__ import annotations

import numpy as np
import pytest

from impedance_diffusion.errors import ConfigError
from impedance_diffusion.perception.base import DetectedObject, SceneDescription
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.semantics.footprints import (
    SegmentationConfig,
    compact_parts,
    dark_rim,
    segment_obstacles,
    upright_base,
)
from impedance_diffusion.semantics.world import ClassNameResolver, PerceptionConfig, perceive_world
from impedance_diffusion.world.camera import OrthoTopCamera, PinholeCeilingCamera
from impedance_diffusion.world.scenario import Arena

ARENA = Arena(4.0, 4.0, 1.0)
PX = 200  # 2 cm per pixel
CAMERA = OrthoTopCamera(4.0, 4.0, PX, PX)
RESOLVER = ClassNameResolver(default_parameter_table())


class EmptyReader:
    """A reader that recognises nothing (every component is left to the footprint step)."""

    name = "empty"

    def read(self, image: np.ndarray) -> SceneDescription:
        return SceneDescription(objects=(), free_text="", reader=self.name)


class FixedReader:
    """A reader that reports one object at fixed metres of the 128 px reader view of ``ARENA``."""

    name = "fixed"

    def __init__(self, name: str, x_m: float, y_m: float) -> None:
        self.name_xy = (name, x_m, y_m)

    def read(self, image: np.ndarray) -> SceneDescription:
        name, x, y = self.name_xy
        u, v = OrthoTopCamera(4.0, 4.0, 128, 128).metres_to_pixels(np.array([[x, y]]))[0]
        obj = DetectedObject(name, float(u), float(v), confidence=0.9, class_name=name)
        return SceneDescription(objects=(obj,), free_text="", reader="fixed")


def _box(image: np.ndarray, camera, x0: float, y0: float, x1: float, y1: float, rgb) -> None:
    """Paint the floor rectangle [x0, x1] x [y0, y1] (metres) in ``rgb``."""
    v, u = np.mgrid[0 : image.shape[0], 0 : image.shape[1]]
    pts = camera.pixels_to_metres(np.stack([u.ravel(), v.ravel()], 1).astype(float)).reshape(*u.shape, 2)
    inside = (pts[..., 0] >= x0) & (pts[..., 0] <= x1) & (pts[..., 1] >= y0) & (pts[..., 1] <= y1)
    image[inside] = rgb


def _two_material_floor(seed: int = 0) -> np.ndarray:
    """Grey concrete on the left, a brown wooden mat on the right, both with pixel noise."""
    rng = np.random.default_rng(seed)
    image = np.full((PX, PX, 3), (150, 150, 150), float)
    _box(image, CAMERA, 2.0, -1.0, 5.0, 5.0, (120, 80, 50))
    return np.clip(image + rng.normal(0, 6, image.shape), 0, 255).astype(np.uint8)


def test_a_second_floor_material_is_floor_and_an_obstacle_on_it_is_found():
    image = _two_material_floor()
    _box(image, CAMERA, 2.8, 1.8, 3.2, 2.2, (30, 30, 35))  # a dark 0.4 m box on the mat
    local = segment_obstacles(image, CAMERA, ARENA)
    assert len(local.components) == 1
    assert np.allclose(local.components[0].centroid_m, (3.0, 2.0), atol=0.03)
    assert local.components[0].area_m2 == pytest.approx(0.16, rel=0.15)
    # the single plane of the older model calls one of the two materials an obstacle
    plane = segment_obstacles(image, CAMERA, ARENA, SegmentationConfig(floor_model="plane"))
    assert max(c.area_m2 for c in plane.components) > 3.0


def test_texture_contrast_widens_the_thresholds():
    rng = np.random.default_rng(1)
    planks = np.repeat(rng.uniform(0.6, 1.4, PX // 8), 8)  # 16 cm planks of strongly varying tone
    grain = np.repeat(planks[None, :], PX, axis=0)
    image = np.clip(np.full((PX, PX, 3), 140.0) * grain[..., None], 0, 255).astype(np.uint8)
    _box(image, CAMERA, 1.0, 1.0, 1.4, 1.4, (10, 10, 10))
    fixed = segment_obstacles(image, CAMERA, ARENA, SegmentationConfig(texture_factor=0.0))
    adaptive = segment_obstacles(image, CAMERA, ARENA)
    assert len(fixed.components) > 3
    assert len(adaptive.components) == 1
    assert np.allclose(adaptive.components[0].centroid_m, (1.2, 1.2), atol=0.03)


def test_the_dark_lens_rim_is_not_floor():
    image = np.full((PX, PX, 3), 170, np.uint8)
    v, u = np.mgrid[0:PX, 0:PX]
    image[np.hypot(u - PX / 2, v - PX / 2) > PX * 0.45] = 3  # a fisheye's black surround
    image[95:105, 95:105] = 5  # a black object in the middle is no rim
    rim = dark_rim(image, 16)
    assert rim[0, 0] and rim[-1, -1] and not rim[100, 100] and not rim[100, 20]
    seg = segment_obstacles(image, CAMERA, ARENA, SegmentationConfig(border_margin_m=0.0, edge_band_m=0.0))
    assert len(seg.components) == 1 and seg.components[0].area_m2 < 0.1


def test_the_lean_of_a_tall_object_is_cut_off_its_footprint():
    camera = PinholeCeilingCamera(4.4, 78.0, 400, 400, (2.0, 2.0))
    image = np.full((400, 400, 3), 170, np.uint8)
    # a 2 m pole of radius 0.1 m at (2.8, 2.0): its silhouette runs from the base out to where its top is seen
    top_x = 2.0 + (2.8 - 2.0) * 4.4 / (4.4 - 2.0)
    _box(image, camera, 2.7, 1.9, top_x + 0.1, 2.1, (40, 40, 160))
    seg = segment_obstacles(image, camera, ARENA)
    (comp,) = seg.components
    assert comp.centroid_m[0] > 3.05  # the silhouette's centre is far out
    base = upright_base(comp, seg.labels, camera, 1.0)
    assert 2.75 < base.centroid_m[0] < 3.05 and base.area_m2 < 0.65 * comp.area_m2
    # an orthographic top view has no lean
    assert upright_base(comp, seg.labels, CAMERA, 1.0) is comp
    world = perceive_world(image, camera, FixedReader("cylinder", 2.8, 2.0), RESOLVER, ARENA)
    (pole,) = world.obstacles
    assert pole.kind == "cylinder" and abs(pole.x_m - 2.8) < 0.2


def test_floor_markings_are_not_unknown_obstacles():
    image = np.full((PX, PX, 3), 170, np.uint8)
    _box(image, CAMERA, 0.5, 1.0, 3.5, 1.05, (200, 40, 40))  # 6 cm red tape (3 pixels)
    _box(image, CAMERA, 1.9, 2.9, 2.1, 3.1, (40, 40, 40))  # a 0.2 m dark box
    world = perceive_world(image, CAMERA, EmptyReader(), RESOLVER, ARENA)
    assert len(world.obstacles) == 1 and world.obstacles[0].kind == "unknown"
    assert abs(world.obstacles[0].y_m - 3.0) < 0.05
    kept = perceive_world(
        image, CAMERA, EmptyReader(), RESOLVER, ARENA, PerceptionConfig(min_unknown_radius_m=0)
    )
    assert len(kept.obstacles) == 2


def test_a_sprawling_unknown_component_is_tiled_and_a_compact_one_is_one_box():
    image = np.full((PX, PX, 3), 170, np.uint8)
    _box(image, CAMERA, 0.5, 0.5, 3.5, 0.7, (40, 40, 40))  # an L of walls
    _box(image, CAMERA, 0.5, 0.5, 0.7, 3.5, (40, 40, 40))
    seg = segment_obstacles(image, CAMERA, ARENA)
    (comp,) = seg.components
    parts = compact_parts(comp, 0.5)
    assert len(parts) >= 10 and sum(p.area_m2 for p in parts) == pytest.approx(comp.area_m2)
    world = perceive_world(image, CAMERA, EmptyReader(), RESOLVER, ARENA)
    covered = sum(o.length_m * o.width_m for o in world.obstacles)
    assert covered < 2.0 * comp.area_m2  # one box would claim the 3 m x 3 m square between the arms
    _box(image, CAMERA, 2.0, 2.0, 2.6, 2.5, (40, 40, 40))
    compact = [c for c in segment_obstacles(image, CAMERA, ARENA).components if c.area_m2 < 0.5]
    assert len(compact_parts(compact[0], 0.5)) == 1


def test_a_component_covering_most_of_the_floor_is_the_floor_model_failing():
    image = np.full((PX, PX, 3), 170, np.uint8)
    _box(image, CAMERA, 0.0, 0.0, 4.0, 2.4, (60, 90, 60))  # most of the view is another colour
    world = perceive_world(
        image, CAMERA, EmptyReader(), RESOLVER, ARENA, PerceptionConfig(max_unknown_share=0.3)
    )
    assert all(o.length_m * o.width_m < 4.0 for o in world.obstacles)


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: SegmentationConfig(floor_model="flat"), "floor_model"),
        (lambda: SegmentationConfig(floor_window_m=0.0), "floor_window_m"),
        (lambda: SegmentationConfig(texture_factor=-1.0), "texture_factor"),
        (lambda: SegmentationConfig(rim_max_value=300), "rim_max_value"),
        (lambda: PerceptionConfig(base_height_fraction=-0.1), "base_height_fraction"),
        (lambda: PerceptionConfig(unknown_tile_m=20.0), "unknown_tile_m"),
    ],
)
def test_new_settings_name_the_bad_field(make, field):
    with pytest.raises(ConfigError, match=field):
        make()
