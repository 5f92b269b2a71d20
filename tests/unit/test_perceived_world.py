"""The perceived world: footprints from the image, unknown obstacles, paper scenarios, tracking, scenario output."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from impedance_diffusion.errors import ConfigError, InputError
from impedance_diffusion.perception.base import DetectedObject, SceneDescription
from impedance_diffusion.perception.crop_classifier import CropClassifier, CropClassifierConfig, CropNet
from impedance_diffusion.perception.crop_data import CROP_CLASSES
from impedance_diffusion.perception.embedded import EmbeddedReader
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.semantics.class_size import fits_class_size, lean_m
from impedance_diffusion.semantics.footprints import SegmentationConfig, footprint_iou, segment_obstacles
from impedance_diffusion.semantics.tracker import PerceivedWorldTracker, TrackerConfig
from impedance_diffusion.semantics.world import (
    ClassNameResolver,
    PerceptionConfig,
    default_mission_points,
    perceive_world,
)
from impedance_diffusion.world.augment import AugmentConfig
from impedance_diffusion.world.camera import OrthoTopCamera, PinholeCeilingCamera
from impedance_diffusion.world.geometry import union_signed_distance_m
from impedance_diffusion.world.render import render_topview
from impedance_diffusion.world.scenario import DEFAULT_SIZES_M, Arena, Motion, Obstacle, Scenario
from impedance_diffusion.world.scenario_io import parse_scenario, scenario_to_dict

PAPER = sorted((Path(__file__).resolve().parents[2] / "scenarios" / "paper").glob("e*.yaml"))
TABLE = default_parameter_table()
RESOLVER = ClassNameResolver(TABLE)
ARENA = Arena(3.5, 3.5, 1.0)


@pytest.fixture(scope="module")
def reader() -> EmbeddedReader:
    return EmbeddedReader.from_pretrained()


class FixedReader:
    """A reader that reports fixed objects ``(class, x_m, y_m[, confidence])`` (confidence 0.8 unless given),
    placed in the reader's top view by their metres."""

    name = "fixed"

    def __init__(self, objects: list[tuple], arena: Arena = ARENA, size_px: int = 128):
        self.objects, self.camera = objects, OrthoTopCamera(arena.width_m, arena.height_m, size_px, size_px)

    def read(self, image: np.ndarray) -> SceneDescription:
        objs = []
        for name, x, y, *confidence in self.objects:
            u, v = self.camera.metres_to_pixels(np.array([[x, y]]))[0]
            score = confidence[0] if confidence else 0.8
            objs.append(DetectedObject(name, float(u), float(v), confidence=score, class_name=name))
        return SceneDescription(objects=tuple(objs), free_text="", reader=self.name)


def _scene(*obstacles: Obstacle) -> Scenario:
    return Scenario("t", ARENA, tuple(obstacles), (0.4, 1.75), (3.1, 1.75))


def _iou(a: Obstacle, b: Obstacle) -> float:
    g = np.mgrid[0:3.5:0.005, 0:3.5:0.005].reshape(2, -1).T
    return footprint_iou(
        lambda p: union_signed_distance_m(a.footprint(), p),
        lambda p: union_signed_distance_m(b.footprint(), p),
        g,
        0.005**2,
    )


def test_large_dark_box_of_no_known_class_is_an_unknown_obstacle_covering_it(reader):
    box = Obstacle("crate", "unknown", 2.3, 2.4, yaw_rad=0.5, length_m=1.1, width_m=0.8, height_m=0.8)
    pole = Obstacle("pole", "cylinder", 1.2, 1.2, radius_m=0.12, height_m=2.0)
    scenario = _scene(box, pole)
    camera = PinholeCeilingCamera(width_px=960, height_px=540)
    world = perceive_world(render_topview(scenario, camera), camera, reader, RESOLVER, ARENA)
    unknown = [i for i in world.items if i.obstacle.kind == "unknown"]
    assert len(unknown) == 1
    assert _iou(unknown[0].obstacle, box) > 0.7
    assert unknown[0].params == TABLE.conservative
    assert world.parameters.for_obstacle(unknown[0].obstacle.name, "chair") == TABLE.conservative
    assert unknown[0].confidence == 0.0 and not unknown[0].height_known
    poles = [i for i in world.items if i.obstacle.kind == "cylinder"]
    assert len(poles) == 1 and math.hypot(poles[0].obstacle.x_m - 1.2, poles[0].obstacle.y_m - 1.2) < 0.02


@pytest.mark.parametrize("footprints", ["learned", "floor-colour"])
def test_a_component_no_detection_explains_is_unknown_and_a_detection_on_bare_floor_is_dropped(footprints):
    pole = Obstacle("pole", "cylinder", 1.0, 1.0, radius_m=0.1)
    seat = Obstacle("seat", "chair", 2.5, 2.5, yaw_rad=0.3, length_m=0.45, width_m=0.45)
    camera = OrthoTopCamera(3.5, 3.5, 350, 350)
    image = render_topview(_scene(pole, seat), camera)
    reader = FixedReader([("cylinder", 1.0, 1.0), ("human", 2.0, 0.5)])
    # no class from the segmenter nor the crop classifier
    never = PerceptionConfig(footprints=footprints, segmenter_class_share=1.5, crop_class_min_prob=2.0)
    world = perceive_world(image, camera, reader, RESOLVER, ARENA, never)
    kinds = sorted(i.obstacle.kind for i in world.items)
    assert kinds == ["cylinder", "unknown"]
    assert world.dropped == (1,)
    chair = next(i.obstacle for i in world.items if i.obstacle.kind == "unknown")
    assert _iou(chair, seat) > (0.8 if footprints == "floor-colour" else 0.7)  # learned: grown by its margin
    assert world.parameters.for_obstacle("cylinder_1", "unknown") == TABLE.for_class("cylinder")


@pytest.mark.parametrize("footprints", ["learned", "floor-colour"])
def test_a_confident_pole_the_footprints_miss_keeps_its_class_size_with_learned_footprints(footprints):
    """The segmenter misses thin bases: a cylinder detection with nothing under it is kept at its default size
    (learned footprints, confidence >= ``unseen_pole_min_confidence``), a person detection is not."""
    seat = Obstacle("seat", "chair", 2.5, 2.5, yaw_rad=0.3, length_m=0.45, width_m=0.45)
    camera = OrthoTopCamera(3.5, 3.5, 350, 350)
    image = render_topview(_scene(seat), camera)
    reader = FixedReader([("chair", 2.5, 2.5), ("cylinder", 1.0, 1.0), ("human", 2.0, 0.5)])
    world = perceive_world(image, camera, reader, RESOLVER, ARENA, PerceptionConfig(footprints=footprints))
    poles = [i for i in world.items if i.obstacle.kind == "cylinder"]
    if footprints == "learned":
        (pole,) = poles
        assert (pole.obstacle.x_m, pole.obstacle.y_m) == pytest.approx((1.0, 1.0), abs=0.03)
        assert pole.obstacle.radius_m == DEFAULT_SIZES_M["cylinder"]["radius_m"] and pole.detection_index == 1
        assert world.dropped == (2,)
    else:
        assert not poles and world.dropped == (1, 2)
    doubtful = PerceptionConfig(footprints=footprints, unseen_pole_min_confidence=0.9)  # the reader says 0.8
    world = perceive_world(image, camera, reader, RESOLVER, ARENA, doubtful)
    assert not [i for i in world.items if i.obstacle.kind == "cylinder"] and world.dropped == (1, 2)


def test_a_footprint_no_detection_explains_takes_the_segmenters_class_when_it_is_clear():
    """The learned footprints' class: the seat the reader missed is a chair, not ``unknown``."""
    pole = Obstacle("pole", "cylinder", 1.0, 1.0, radius_m=0.1)
    seat = Obstacle("seat", "chair", 2.5, 2.5, yaw_rad=0.3, length_m=0.45, width_m=0.45)
    camera = OrthoTopCamera(3.5, 3.5, 350, 350)
    world = perceive_world(
        render_topview(_scene(pole, seat), camera),
        camera,
        FixedReader([("cylinder", 1.0, 1.0)]),
        RESOLVER,
        ARENA,
    )
    (chair,) = [i for i in world.items if i.detection_index is None]
    assert chair.obstacle.kind == "chair" and chair.class_name == "chair" and chair.confidence >= 0.6
    assert _iou(chair.obstacle, seat) > 0.7
    assert world.parameters.for_obstacle(chair.obstacle.name, "unknown") == TABLE.for_class("chair")


@pytest.mark.parametrize("path", PAPER, ids=lambda p: p.stem)
def test_paper_scenario_perceived_within_10_cm_and_30_percent_radius(path, reader):
    scenario = parse_scenario(__import__("yaml").safe_load(path.read_text()), str(path))
    camera = PinholeCeilingCamera(width_px=960, height_px=540)
    world = perceive_world(render_topview(scenario, camera), camera, reader, RESOLVER, scenario.arena)
    assert len(world.items) == len(scenario.obstacles)
    for o in scenario.obstacles:
        d = [math.hypot(p.x_m - o.x_m, p.y_m - o.y_m) for p in world.obstacles]
        best = world.obstacles[int(np.argmin(d))]
        assert min(d) < 0.10, o.name
        assert best.bounding_radius_m() == pytest.approx(o.bounding_radius_m(), rel=0.30), o.name
        assert best.kind == o.kind, o.name


def test_segmentation_is_robust_to_photometric_changes():
    pole = Obstacle("pole", "cylinder", 1.0, 2.0, radius_m=0.1)
    cart = Obstacle(
        "cart", "trolley", 2.3, 1.4, yaw_rad=1.0, length_m=0.8, width_m=0.5, color_rgb=(90, 120, 150)
    )
    camera = OrthoTopCamera(3.5, 3.5, 350, 350)
    augment = AugmentConfig(shadow_prob=1.0, floor_texture_prob=1.0, brightness=0.2, noise_std_max=6.0)
    for seed in range(3):
        image = render_topview(_scene(pole, cart), camera, rng=np.random.default_rng(seed), augment=augment)
        seg = segment_obstacles(image, camera, ARENA)
        assert len(seg.components) == 2, seed
        areas = sorted(c.area_m2 for c in seg.components)
        assert areas[0] == pytest.approx(math.pi * 0.01, rel=0.35)
        assert areas[1] == pytest.approx(0.4, rel=0.25)


def test_to_scenario_validates_and_round_trips():
    pole = Obstacle("pole", "cylinder", 1.75, 1.75, radius_m=0.1)
    edge = Obstacle("edge", "unknown", 3.3, 0.5, length_m=0.5, width_m=0.3)  # crosses the arena's edge
    camera = OrthoTopCamera(3.5, 3.5, 350, 350)
    world = perceive_world(
        render_topview(_scene(pole, edge), camera),
        camera,
        FixedReader([("cylinder", 1.75, 1.75)]),
        RESOLVER,
        ARENA,
    )
    start, goal = default_mission_points(world.obstacles, ARENA)
    scenario = world.to_scenario(ARENA, start, goal)
    back = parse_scenario(scenario_to_dict(scenario), "perceived")
    assert [o.kind for o in back.obstacles] == [o.kind for o in world.obstacles]
    assert world.to_dict()["obstacles"][0]["class"] in ("cylinder", "unknown")


def test_tracker_estimates_a_walking_humans_velocity_from_a_rendered_sequence(reader):
    walker = Obstacle(
        "walker",
        "human",
        1.0,
        1.2,
        radius_m=0.25,
        height_m=1.75,
        motion=Motion(((3.0, 2.2),), 0.5, loop=False),
    )
    pole = Obstacle("pole", "cylinder", 2.5, 0.6, radius_m=0.1)
    scenario = _scene(walker, pole)
    camera = OrthoTopCamera(3.5, 3.5, 256, 256)
    tracker = PerceivedWorldTracker(ARENA)
    names = set()
    for t in np.arange(0.0, 1.6, 0.2):
        world = perceive_world(
            render_topview(scenario, camera, t_s=float(t)), camera, reader, RESOLVER, ARENA
        )
        world = tracker.update(world, float(t))
        names |= {o.name for o in world.obstacles if o.kind == "human"}
    assert len(names) == 1
    (name,) = names
    true_v = 0.5 * np.array([2.0, 1.0]) / math.hypot(2.0, 1.0)
    assert np.linalg.norm(tracker.velocities_m_s()[name] - true_v) < 0.1
    human = next(o for o in world.obstacles if o.name == name)
    assert human.motion is not None and human.motion.speed_m_s == pytest.approx(0.5, abs=0.1)
    assert world.parameters.for_obstacle(name, "unknown") == TABLE.for_class("human")
    static = next(o for o in world.obstacles if o.kind == "cylinder")
    assert static.motion is None


def test_tracker_gate_starts_a_new_track_for_a_jump():
    tracker = PerceivedWorldTracker(ARENA, TrackerConfig(gate_m=0.3))
    camera = OrthoTopCamera(3.5, 3.5, 200, 200)
    names = []
    for t, x in ((0.0, 1.0), (0.5, 2.5)):
        scenario = _scene(Obstacle("p", "human", x, 1.75, radius_m=0.25))
        world = perceive_world(
            render_topview(scenario, camera), camera, FixedReader([("human", x, 1.75)]), RESOLVER, ARENA
        )
        names.append(tracker.update(world, t).obstacles[0].name)
    assert names[0] != names[1]
    with pytest.raises(InputError, match="t_s"):
        tracker.update(world, 0.5)


def test_configs_name_the_bad_field():
    with pytest.raises(ConfigError, match="darker_ratio"):
        SegmentationConfig(darker_ratio=1.5)
    with pytest.raises(ConfigError, match="reader_image_px"):
        PerceptionConfig(reader_image_px=3)
    with pytest.raises(ConfigError, match="gate_m"):
        TrackerConfig(gate_m=-1.0)


def test_image_of_the_wrong_size_is_one_line():
    camera = OrthoTopCamera(3.5, 3.5, 100, 100)
    with pytest.raises(InputError, match="camera is 100x100"):
        perceive_world(np.zeros((50, 60, 3), np.uint8), camera, FixedReader([]), RESOLVER, ARENA)


def test_misplaced_detection_is_not_the_truth_but_the_image_component():
    """The centre comes from the image component, not from where the reader points (within the match gate)."""
    pole = Obstacle("pole", "cylinder", 1.5, 1.5, radius_m=0.15)
    camera = OrthoTopCamera(3.5, 3.5, 350, 350)
    image = render_topview(_scene(pole), camera)
    for footprints, margin_m in (("floor-colour", 0.0), ("learned", PerceptionConfig().learned_margin_m)):
        config = PerceptionConfig(footprints=footprints)
        world = perceive_world(image, camera, FixedReader([("cylinder", 1.58, 1.5)]), RESOLVER, ARENA, config)
        (o,) = world.obstacles
        assert math.hypot(o.x_m - 1.5, o.y_m - 1.5) < 0.01, footprints
        assert o.radius_m == pytest.approx(0.15 + margin_m, rel=0.05), footprints
    assert replace(o, name="x").kind == "cylinder"


def test_a_pale_object_only_partly_segmented_gets_its_class_size_at_the_detection():
    cart = Obstacle(
        "cart", "trolley", 2.0, 1.5, yaw_rad=0.4, length_m=0.8, width_m=0.5, color_rgb=(185, 185, 190)
    )
    camera = OrthoTopCamera(3.5, 3.5, 350, 350)
    image = render_topview(_scene(cart), camera)
    world = perceive_world(image, camera, FixedReader([("trolley", 2.0, 1.5)]), RESOLVER, ARENA)
    (o,) = world.obstacles
    assert o.kind == "trolley" and math.hypot(o.x_m - 2.0, o.y_m - 1.5) < 0.1
    assert o.bounding_radius_m() >= cart.bounding_radius_m() - 1e-9


def test_a_camera_that_sees_past_the_arena_edge_adds_no_edge_obstacle():
    pole = Obstacle("pole", "cylinder", 1.75, 1.75, radius_m=0.1)
    shifted = OrthoTopCamera(3.5, 3.5, 350, 350, (-0.08, 0.04))  # the true view, 8 cm / 4 cm off
    nominal = OrthoTopCamera(3.5, 3.5, 350, 350)
    image = render_topview(_scene(pole), shifted)
    world = perceive_world(image, nominal, FixedReader([("cylinder", 1.83, 1.71)]), RESOLVER, ARENA)
    assert [o.kind for o in world.obstacles] == ["cylinder"]
    with pytest.raises(ConfigError, match="edge_band_m"):
        SegmentationConfig(edge_band_m=-1.0)


@pytest.mark.parametrize(
    ("called", "length_m", "width_m", "kind"),
    [
        ("trolley", 1.0, 0.7, "unknown"),  # a crate: no trolley is 0.7 m wide
        ("trolley", 1.3, 0.5, "unknown"),  # nor 1.3 m long
        ("trolley", 0.8, 0.5, "trolley"),
        ("chair", 0.8, 0.6, "unknown"),
        ("chair", 0.5, 0.45, "chair"),
        ("cylinder", 0.6, 0.6, "unknown"),  # a 0.6 m box is no pole
        ("human", 0.45, 0.45, "human"),
    ],
)
def test_a_detection_whose_footprint_does_not_fit_its_class_size_is_unknown(called, length_m, width_m, kind):
    """The reader's class against the footprint's size (the segmenter's and the crop classifier's own class
    votes are turned off: they would call the 0.45 m box a chair, see the next tests)."""
    box = Obstacle("thing", "unknown", 2.0, 1.6, yaw_rad=0.4, length_m=length_m, width_m=width_m)
    camera = OrthoTopCamera(3.5, 3.5, 350, 350)
    world = perceive_world(
        render_topview(_scene(box), camera),
        camera,
        FixedReader([(called, 2.0, 1.6)]),
        RESOLVER,
        ARENA,
        PerceptionConfig(segmenter_override_share=2.0, crop_class_min_prob=2.0),
    )
    (item,) = world.items
    assert item.obstacle.kind == kind
    assert item.params == (TABLE.conservative if kind == "unknown" else TABLE.for_class(called))
    assert _iou(item.obstacle, box) > 0.6


def test_the_segmenters_clear_class_replaces_the_readers_for_a_detections_footprint():
    """A flat 0.45 m box the reader calls a person: the segmenter gives its footprint to ``chair`` with more than
    ``segmenter_override_share`` of its obstacle probability, so it is a chair with the chair's parameters;
    with the override off the reader's class stands (the crop classifier is off in both)."""
    box = Obstacle("thing", "unknown", 2.0, 1.6, yaw_rad=0.4, length_m=0.45, width_m=0.45)
    camera = OrthoTopCamera(3.5, 3.5, 350, 350)
    image = render_topview(_scene(box), camera)
    reader = FixedReader([("human", 2.0, 1.6)])
    no_crop = PerceptionConfig(crop_class_min_prob=2.0)
    (item,) = perceive_world(image, camera, reader, RESOLVER, ARENA, no_crop).items
    assert (item.class_name, item.obstacle.kind, item.params) == ("chair", "chair", TABLE.for_class("chair"))
    assert item.detection_index == 0 and _iou(item.obstacle, box) > 0.6
    off = PerceptionConfig(segmenter_override_share=2.0, crop_class_min_prob=2.0)
    (kept,) = perceive_world(image, camera, reader, RESOLVER, ARENA, off).items
    assert (kept.class_name, kept.params) == ("human", TABLE.for_class("human"))
    with pytest.raises(ConfigError, match="segmenter_override_share"):
        PerceptionConfig(segmenter_override_share=-0.1)


def test_the_size_a_class_may_show_grows_with_its_lean_away_from_the_camera():
    """Seen from 4.4 m, a 1 m tall trolley 1.7 m from the nadir leans 0.5 m outward, one 1.25 m away 0.37 m:
    a footprint 0.9 m wide along the lean there may be a trolley; under the camera or across the lean not."""
    camera = PinholeCeilingCamera(width_px=960, height_px=540)  # nadir (1.75, 1.75)
    assert lean_m(camera, (1.75, 1.75), 1.0)[0] == 0.0
    assert lean_m(camera, (3.45, 1.75), 1.0)[0] == pytest.approx(0.5)
    assert lean_m(OrthoTopCamera(3.5, 3.5, 350, 350), (3.45, 1.75), 1.0)[0] == 0.0
    ortho = OrthoTopCamera(3.5, 3.5, 700, 700)

    def component(x_m: float, yaw_rad: float):
        box = Obstacle("b", "unknown", x_m, 1.75, yaw_rad=yaw_rad, length_m=0.95, width_m=0.9)
        (comp,) = segment_obstacles(render_topview(_scene(box), ortho), ortho, ARENA).components
        return comp

    assert fits_class_size("trolley", component(3.0, math.pi / 2), camera, 0.05)  # its width along the lean
    assert not fits_class_size("trolley", component(1.75, math.pi / 2), camera, 0.05)  # no lean at the nadir
    assert not fits_class_size("trolley", component(3.0, 0.0), camera, 0.05)  # its width across the lean
    assert fits_class_size("unknown", component(1.75, 0.0), camera, 0.05)


def test_a_learned_footprint_may_show_the_lean_of_a_lower_height_and_a_poles_none():
    """A learned base is checked with the lean of ``lean_height_m``: 0.5 m high, 1.25 m from the nadir of a 4.4 m
    camera, is 0.16 m. A 0.70 m person-like disc passes there (largest 0.56 m + 0.05 m), not under the camera;
    a pole of that size is clutter wherever it stands; a chair 0.72 m along the lean passes, 0.85 m does not."""
    camera = PinholeCeilingCamera(width_px=960, height_px=540)  # nadir (1.75, 1.75)
    ortho = OrthoTopCamera(3.5, 3.5, 700, 700)

    def component(obstacle: Obstacle):
        (comp,) = segment_obstacles(render_topview(_scene(obstacle), ortho), ortho, ARENA).components
        return comp

    away = component(Obstacle("d", "cylinder", 3.0, 1.75, radius_m=0.35))
    under = component(Obstacle("d", "cylinder", 1.75, 1.75, radius_m=0.35))
    assert fits_class_size("human", away, camera, 0.05, lean_height_m=0.5)
    assert not fits_class_size("human", away, camera, 0.05)  # the whole-component check allows a person none
    assert not fits_class_size("human", under, camera, 0.05, lean_height_m=0.5)
    assert not fits_class_size("cylinder", away, camera, 0.05, lean_height_m=0.5)
    for length_m, fits in ((0.72, True), (0.85, False)):
        seat = component(Obstacle("s", "unknown", 3.0, 1.75, length_m=length_m, width_m=0.5))
        assert fits_class_size("chair", seat, camera, 0.05, lean_height_m=0.5) is fits


def _sure_classifier(class_name: str, logit: float) -> CropClassifier:
    """A crop classifier that gives every window ``class_name`` with the softmax of ``logit`` against zeros."""
    net = CropNet.from_config(CropClassifierConfig(image_size_px=16, channels=(4,)))
    with torch.no_grad():
        net.head.weight.zero_()
        net.head.bias.zero_()
        net.head.bias[CROP_CLASSES.index(class_name)] = logit
    return CropClassifier(net)


def test_the_crop_classifiers_clear_class_replaces_the_readers_and_unknown_is_conservative():
    """A 0.45 m box the reader calls a chair (the segmenter's vote off): a crop classifier sure it is a person
    (p = 0.97) makes it a person with the person's parameters; one that is unsure (p = 0.37, under
    ``crop_class_min_prob``) leaves the chair; one sure it is clutter makes it ``unknown``, conservative, with
    confidence 0. Gates neither give nor take a class this way: a window on one of a gate's posts alone looks
    like a pole, and one on a single footprint shows no joined posts."""
    box = Obstacle("thing", "unknown", 2.0, 1.6, yaw_rad=0.4, length_m=0.45, width_m=0.45)
    camera = OrthoTopCamera(3.5, 3.5, 350, 350)
    image = render_topview(_scene(box), camera)
    config = PerceptionConfig(segmenter_override_share=2.0)

    def perceived(classifier: CropClassifier, called: str = "chair"):
        reader = FixedReader([(called, 2.0, 1.6)])
        (item,) = perceive_world(image, camera, reader, RESOLVER, ARENA, config, classifier=classifier).items
        return item

    person = perceived(_sure_classifier("human", 5.0))
    assert (person.class_name, person.obstacle.kind, person.params) == (
        "human",
        "human",
        TABLE.for_class("human"),
    )
    assert perceived(_sure_classifier("human", 1.0)).class_name == "chair"
    assert perceived(_sure_classifier("gate", 5.0)).class_name == "chair"  # a window shows no joined posts
    clutter = perceived(_sure_classifier("unknown", 5.0))
    assert (clutter.obstacle.kind, clutter.params, clutter.confidence) == ("unknown", TABLE.conservative, 0.0)
    assert _iou(clutter.obstacle, box) > 0.6
    post = Obstacle("post", "cylinder", 2.0, 1.6, radius_m=0.05)
    image = render_topview(_scene(post), camera)
    assert perceived(_sure_classifier("cylinder", 5.0), called="gate").class_name == "gate"


def test_a_doubtful_pole_the_footprints_miss_is_kept_when_the_crop_classifier_sees_a_pole_there():
    """Below ``unseen_pole_min_confidence`` a pole detection with nothing under it is kept only when the crop
    classifier, on the window at the detection, calls it a pole (``unseen_crop_min_confidence``)."""
    seat = Obstacle("seat", "chair", 2.5, 2.5, yaw_rad=0.3, length_m=0.45, width_m=0.45)
    camera = OrthoTopCamera(3.5, 3.5, 350, 350)
    image = render_topview(_scene(seat), camera)
    reader = FixedReader([("chair", 2.5, 2.5), ("cylinder", 1.0, 1.0)])
    doubtful = PerceptionConfig(unseen_pole_min_confidence=0.9, unseen_crop_min_confidence=0.5)  # it says 0.8

    def poles(classifier: CropClassifier, config: PerceptionConfig = doubtful) -> list:
        world = perceive_world(image, camera, reader, RESOLVER, ARENA, config, classifier=classifier)
        return [i for i in world.items if i.detection_index == 1]  # the chair may be called a pole too

    (pole,) = poles(_sure_classifier("cylinder", 5.0))
    assert (pole.obstacle.x_m, pole.obstacle.y_m) == pytest.approx((1.0, 1.0), abs=0.03)
    assert pole.obstacle.kind == "cylinder"
    assert not poles(_sure_classifier("unknown", 5.0))
    assert not poles(_sure_classifier("cylinder", 5.0), replace(doubtful, unseen_crop_min_confidence=0.85))


def test_a_confirmed_gate_stands_on_the_posts_found_on_the_map_and_takes_a_post_read_as_a_pole():
    """A gate at yaw 0.6 rad between two poles (as in E2): the reader sees the gate 0.1 m off its centre, one
    of its posts as a doubtful pole (0.5) and the two poles (0.8), a gate's span apart across the gate. With the
    crop classifier calling the gate's window a gate, the gate stands on the posts the post search finds (axis
    within 5 degrees, posts within 4 cm), not on the poles, and the doubtful pole is dropped as one of its
    posts; when the classifier does not call it a gate, the doubtful pole is kept as before."""
    gate = Obstacle("g", "gate", 1.8, 1.7, yaw_rad=0.6, opening_m=0.8, post_radius_m=0.05, height_m=1.6)
    across = 0.5 * np.array([math.cos(0.6), math.sin(0.6)])  # the gate's local x axis
    poles = [
        Obstacle(f"p{k}", "cylinder", *(np.array([1.8, 1.7]) + sign * across), radius_m=0.1, height_m=2.0)
        for k, sign in enumerate((1, -1))
    ]
    posts = gate.gate_post_centres_m()
    camera = OrthoTopCamera(3.5, 3.5, 350, 350)
    image = render_topview(_scene(gate, *poles), camera)
    reader = FixedReader(
        [("gate", 1.9, 1.75), ("cylinder", *posts[0], 0.5)] + [("cylinder", p.x_m, p.y_m) for p in poles]
    )
    config = PerceptionConfig(segmenter_override_share=2.0)
    world = perceive_world(
        image, camera, reader, RESOLVER, ARENA, config, classifier=_sure_classifier("gate", 5.0)
    )
    item, *kept = sorted(world.items, key=lambda i: i.obstacle.kind != "gate")
    assert item.obstacle.kind == "gate" and item.detection_index == 0 and world.dropped == (1,)
    assert sorted((i.obstacle.kind, i.detection_index) for i in kept) == [("cylinder", 2), ("cylinder", 3)]
    axis_err = abs((item.obstacle.yaw_rad - gate.yaw_rad + math.pi / 2) % math.pi - math.pi / 2)
    assert math.degrees(axis_err) < 5.0
    found = item.obstacle.gate_post_centres_m()
    assert max(np.min(np.linalg.norm(found - p, axis=1)) for p in posts) < 0.04
    world = perceive_world(
        image, camera, reader, RESOLVER, ARENA, config, classifier=_sure_classifier("unknown", 0.5)
    )
    assert 1 in {i.detection_index for i in world.items if i.obstacle.kind == "cylinder"}
