"""The crop classifier: floor windows, network, checkpoint, training, resumption and the shipped weights."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from impedance_diffusion.errors import CheckpointError, ConfigError, InputError
from impedance_diffusion.perception.crop_classifier import CropClassifier, CropClassifierConfig, CropNet
from impedance_diffusion.perception.crop_data import (
    CROP_CLASSES,
    flat_look_crops,
    floor_window,
    with_flat_clutter,
)
from impedance_diffusion.perception.crop_train import (
    CropTrainConfig,
    class_weights,
    evaluate_crops,
    train_crop_classifier,
)
from impedance_diffusion.semantics.class_size import fits_class_size
from impedance_diffusion.semantics.footprints import segment_obstacles
from impedance_diffusion.world.camera import OrthoTopCamera
from impedance_diffusion.world.render import render_topview
from impedance_diffusion.world.scenario import Arena, Obstacle, Scenario

TINY = CropClassifierConfig(image_size_px=16, window_m=1.0, channels=(4, 8), class_names=("red", "blue"))


def test_a_floor_window_is_centred_on_its_point_in_metres():
    camera = OrthoTopCamera(4.0, 4.0, 400, 400)  # 1 cm a pixel
    image = np.full((400, 400, 3), 200, dtype=np.uint8)
    image[145:155, 145:155] = (255, 0, 0)  # a 0.1 m red square centred on (1.5, 2.5) m (y up, rows down)
    window = floor_window(image, camera, (1.5, 2.5), 0.5, 50)  # 1 cm a pixel too
    assert tuple(window[25, 25]) == (255, 0, 0) and tuple(window[0, 0]) == (200, 200, 200)
    red = np.argwhere((window == (255, 0, 0)).all(axis=2))
    np.testing.assert_allclose(red.mean(axis=0), (24.5, 24.5), atol=0.01)
    moved = floor_window(image, camera, (1.7, 2.5), 0.5, 50)  # the square 0.2 m to the left of centre
    red = np.argwhere((moved == (255, 0, 0)).all(axis=2))
    np.testing.assert_allclose(red.mean(axis=0), (24.5, 4.5), atol=0.01)
    north = floor_window(image, camera, (1.5, 2.7), 0.5, 50)  # 0.2 m below the centre, as in the top view
    red = np.argwhere((north == (255, 0, 0)).all(axis=2))
    np.testing.assert_allclose(red.mean(axis=0), (44.5, 24.5), atol=0.01)


def test_flat_look_crops_show_each_obstacle_at_the_centre_with_its_class():
    crops, labels = flat_look_crops(3, 1.5, 32, seed=0)
    assert crops.shape[1:] == (32, 32, 3) and crops.dtype == np.uint8 and len(crops) == len(labels) > 3
    assert set(labels) <= set(range(len(CROP_CLASSES)))
    centre = crops[:, 13:19, 13:19].astype(float).mean(axis=(1, 2, 3))
    corners = crops[:, :3, :3].astype(float).mean(axis=(1, 2, 3))
    assert (
        np.mean(np.abs(centre - corners) > 10) > 0.6
    )  # most windows have something other than floor in the middle


def test_flat_clutter_is_too_large_for_every_class_and_clear_of_the_scene():
    pole = Obstacle("pole", "cylinder", 1.75, 1.75, radius_m=0.1)
    scene = Scenario("s", Arena(3.5, 3.5), (pole,), (0.3, 0.3), (3.2, 3.2))
    camera = OrthoTopCamera(3.5, 3.5, 350, 350)
    for seed in range(5):
        cluttered = with_flat_clutter(scene, np.random.default_rng(seed), 2)
        added = cluttered.obstacles[1:]
        assert cluttered.obstacles[0] == pole and 1 <= len(added) <= 2
        for box in added:
            assert box.kind == "unknown" and pole.signed_distance_m(np.array([[box.x_m, box.y_m]]))[0] > 0.3
            alone = Scenario("b", scene.arena, (box,), scene.start_m, scene.goal_m)
            (component,) = segment_obstacles(render_topview(alone, camera), camera, scene.arena).components
            assert not any(fits_class_size(k, component, camera, 0.05) for k in ("chair", "trolley", "human"))


def _two_colour_crops(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    labels = rng.integers(2, size=n)
    crops = np.full((n, 16, 16, 3), 128, dtype=np.uint8)
    crops[labels == 0, 4:12, 4:12] = (220, 30, 30)
    crops[labels == 1, 4:12, 4:12] = (30, 30, 220)
    return crops, labels.astype(np.int64)


def _tiny_run(tmp_path, name, steps, **kw):
    config = CropTrainConfig(
        steps=steps,
        batch_size=8,
        warmup_steps=1,
        checkpoint_every_steps=2,
        log_every_steps=1,
        eval_every_steps=0,
        **kw,
    )
    return train_crop_classifier(
        tmp_path / name, _two_colour_crops(64, np.random.default_rng(0)), config, TINY
    )


def test_training_tells_two_looks_apart(tmp_path):
    final = _tiny_run(tmp_path, "learn", 60, learning_rate=1e-2)
    crops, labels = _two_colour_crops(40, np.random.default_rng(1))
    scores = evaluate_crops(CropClassifier.from_pretrained(final), crops, labels)
    assert scores["accuracy"] >= 0.95 and scores["balanced_accuracy"] >= 0.95


def test_a_resumed_run_equals_an_unbroken_one(tmp_path):
    unbroken = CropNet.from_pretrained(_tiny_run(tmp_path, "a", 4))
    _tiny_run(tmp_path, "b", 4, max_wall_s=1e-9)  # stops after its first step
    state = json.loads((tmp_path / "b" / "last" / "training_state.json").read_text())
    assert state["global_step"] == 1
    resumed = CropNet.from_pretrained(_tiny_run(tmp_path, "b", 4))
    for (key, a), b in zip(unbroken.state_dict().items(), resumed.state_dict().values(), strict=True):
        assert torch.equal(a, b), key


def test_resuming_with_other_settings_is_refused(tmp_path):
    _tiny_run(tmp_path, "c", 2)
    with pytest.raises(ConfigError, match="learning_rate"):
        _tiny_run(tmp_path, "c", 3, learning_rate=1e-2)


def test_rare_classes_weigh_more_and_absent_ones_nothing():
    weights = class_weights(np.array([0] * 90 + [1] * 10), 3)
    assert weights[1] / weights[0] == pytest.approx(3.0) and weights[2] == 0.0
    assert float(weights[:2].mean()) == pytest.approx(1.0)


def test_a_checkpoint_round_trips_and_a_foreign_one_is_refused(tmp_path):
    model = CropNet.from_config(TINY, seed=3)
    model.save_pretrained(tmp_path / "ok")
    loaded = CropNet.from_pretrained(tmp_path / "ok")
    x = torch.rand(2, 3, 16, 16)
    torch.testing.assert_close(model.eval()(x), loaded(x))
    meta = json.loads((tmp_path / "ok" / "config.json").read_text())
    meta["type"] = "something.else"
    (tmp_path / "ok" / "config.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="config.json"):
        CropNet.from_pretrained(tmp_path / "ok")


def test_windows_of_the_wrong_shape_are_one_clear_error():
    classifier = CropClassifier(CropNet.from_config(TINY))
    with pytest.raises(InputError, match=r"\(N, 16, 16, 3\) uint8"):
        classifier.classify_windows(np.zeros((1, 8, 8, 3), dtype=np.uint8))
    assert classifier.classify_windows(np.zeros((0, 16, 16, 3), dtype=np.uint8)).shape == (0, 2)


def test_the_shipped_classifier_names_flat_look_obstacles():
    """The shipped weights on flat-look crops of scenes never trained on (another seed)."""
    classifier = CropClassifier.from_pretrained()
    assert classifier.class_names == CROP_CLASSES
    size = classifier.model.config
    crops, labels = flat_look_crops(12, size.window_m, size.image_size_px, seed=12345)
    assert evaluate_crops(classifier, crops, labels)["accuracy"] >= 0.9
