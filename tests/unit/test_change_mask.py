"""The empty-arena background: a change mask that keeps textured floor free and finds what was put on it."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from impedance_diffusion.errors import ConfigError, InputError
from impedance_diffusion.perception.base import DetectedObject, SceneDescription
from impedance_diffusion.perception.embedded import EmbeddedReader
from impedance_diffusion.pipeline import MissionConfig, perceive_image_world
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.semantics.change_mask import ChangeMaskConfig, change_mask
from impedance_diffusion.semantics.footprints import SegmentationConfig, segment_obstacles
from impedance_diffusion.semantics.world import ClassNameResolver, changed_obstacles, perceive_world
from impedance_diffusion.world.scenario import Arena
from tests.textured_scenes import ARENA_M, score_world, textured_scene

ARENA = Arena(ARENA_M, ARENA_M)


@pytest.fixture(scope="module")
def reader():
    return EmbeddedReader.from_pretrained()


@pytest.fixture(scope="module")
def resolver():
    return ClassNameResolver(default_parameter_table())


def _free(scene, margin_px: int = 10) -> np.ndarray:
    return ~ndimage.binary_dilation(scene.occupied, iterations=margin_px)


@pytest.mark.parametrize(("seed", "floor"), [(10, "wood"), (11, "tile"), (12, "wood")])
def test_change_mask_ignores_texture_exposure_noise_and_jpeg_and_finds_the_objects(seed, floor):
    scene = textured_scene(seed, floor)
    mask = change_mask(scene.image, scene.background)
    assert np.count_nonzero(mask & _free(scene)) / np.count_nonzero(_free(scene)) < 0.002
    for obstacle in scene.obstacles:
        covered = np.count_nonzero(mask & obstacle.mask) / np.count_nonzero(obstacle.mask)
        assert covered > 0.9, (obstacle.kind, covered)


def test_the_same_shot_twice_has_no_change():
    scene = textured_scene(3, "tile", kinds=())
    assert not change_mask(scene.image, scene.image).any()
    assert not change_mask(scene.background, scene.background).any()


@pytest.mark.parametrize(("seed", "floor"), [(0, "wood"), (1, "tile")])
def test_background_removes_false_obstacles_and_keeps_every_footprint(seed, floor, reader, resolver):
    scene = textured_scene(seed, floor)
    colour = MissionConfig(footprints="floor-colour")
    plain = perceive_image_world(scene.image, scene.camera, ARENA, colour, reader=reader, retriever=resolver)
    with_bg = perceive_image_world(
        scene.image, scene.camera, ARENA, reader=reader, retriever=resolver, background=scene.background
    )
    before, after = score_world(plain, scene), score_world(with_bg, scene)
    # the floor texture alone makes obstacles of the floor colour model without the background ...
    assert before["false_share"] > 0.05 and before["perceived"] > 10, before
    # ... and none with it: every drawn obstacle has a footprint, the bare floor stays free
    assert after["false_share"] < 0.005 and after["false_share"] < before["false_share"] / 20, after
    assert after["found"] == after["obstacles"] == 2, after
    assert after["perceived"] <= 4, after
    for drawn in scene.obstacles:
        centre = drawn.centre_m(scene.camera)
        nearest = min(np.hypot(o.x_m - centre[0], o.y_m - centre[1]) for o in with_bg.obstacles)
        assert nearest < 0.15, drawn.kind


def test_changed_obstacles_are_unknown_boxes_over_what_was_put_down():
    scene = textured_scene(2, "wood")
    obstacles = changed_obstacles(scene.image, scene.background, scene.camera, ARENA)
    assert 2 <= len(obstacles) <= 4 and all(o.kind == "unknown" for o in obstacles)
    for drawn in scene.obstacles:
        centre = drawn.centre_m(scene.camera)
        assert min(np.hypot(o.x_m - centre[0], o.y_m - centre[1]) for o in obstacles) < 0.15


def test_segmentation_with_a_background_uses_the_change_mask_not_the_floor_colour():
    scene = textured_scene(4, "wood", kinds=())
    plain = segment_obstacles(scene.image, scene.camera, ARENA)
    with_bg = segment_obstacles(scene.image, scene.camera, ARENA, background=scene.background)
    assert len(plain.components) > 10 and len(with_bg.components) == 0


def test_a_background_of_another_size_is_one_line_naming_both_sizes(reader, resolver):
    scene = textured_scene(5, "tile")
    small = scene.background[:300, :340]
    with pytest.raises(InputError) as err:
        perceive_image_world(
            scene.image, scene.camera, ARENA, reader=reader, retriever=resolver, background=small
        )
    message = str(err.value)
    assert "\n" not in message and "340 x 300" in message and "350 x 350" in message


def test_configs_are_validated():
    with pytest.raises(ConfigError, match="noise_sigmas"):
        ChangeMaskConfig(noise_sigmas=0.0)
    with pytest.raises(ConfigError, match="change"):
        SegmentationConfig(change="strict")


class _FixedReader:
    """A reader that sees a chair in the middle of every view (a reader fooled by the floor pattern)."""

    name = "fixed"

    def read(self, image):
        h, w = image.shape[:2]
        chair = DetectedObject("chair", (w - 1) / 2, (h - 1) / 2, confidence=0.9, class_name="chair")
        return SceneDescription((chair,), "a chair", self.name, (w, h))


def test_a_detection_without_change_under_it_is_dropped_and_a_change_without_detection_is_unknown(resolver):
    empty = textured_scene(6, "wood", kinds=())
    world = perceive_world(
        empty.image, empty.camera, _FixedReader(), resolver, ARENA, background=empty.background
    )
    assert world.items == () and world.dropped == (0,)

    scene = textured_scene(6, "tile", kinds=("box",))
    world = perceive_world(
        scene.image, scene.camera, _FixedReader(), resolver, ARENA, background=scene.background
    )
    centre = scene.obstacles[0].centre_m(scene.camera)
    (item,) = [
        i for i in world.items if np.hypot(i.obstacle.x_m - centre[0], i.obstacle.y_m - centre[1]) < 0.15
    ]
    assert np.hypot(centre[0] - ARENA_M / 2, centre[1] - ARENA_M / 2) > 0.6  # the chair is not over the box
    assert item.class_name == "unknown" and item.params == resolver.table.conservative
    assert not item.height_known
    assert 0 in world.dropped  # the chair on bare floor
