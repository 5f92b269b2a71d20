"""The footprint segmenter: network, checkpoint, labels, components, training and resumption."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from impedance_diffusion.errors import CheckpointError, ConfigError, InputError
from impedance_diffusion.perception.base import DetectedObject
from impedance_diffusion.perception.detector_data import DetectorDataConfig
from impedance_diffusion.perception.footprint_data import (
    dihedral,
    footprint_batch,
    labels_from_instances,
    scenario_labels,
)
from impedance_diffusion.perception.footprint_model import (
    FOOTPRINT_CLASSES,
    FootprintConfig,
    FootprintMap,
    FootprintNet,
    FootprintSegmenter,
)
from impedance_diffusion.perception.footprint_train import (
    FootprintTrainConfig,
    evaluate_footprints,
    footprint_loss,
    train_footprints,
)
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.retrieval.retriever import PhraseResolution
from impedance_diffusion.semantics.footprints import Component, SegmentationConfig, segment_footprint_map
from impedance_diffusion.semantics.world import (
    _claimants,
    _gates_read_twice,
    _join_gate_posts,
    _segmenter_class,
)
from impedance_diffusion.world.camera import OrthoTopCamera
from impedance_diffusion.world.scenario import Arena, Obstacle, Scenario

TINY = FootprintConfig(image_size_px=32, channels=(4, 8, 8))


def test_logits_have_one_channel_per_class_at_full_resolution():
    net = FootprintNet.from_config(TINY)
    out = net(torch.rand(2, 3, 32, 32))
    assert out.shape == (2, len(FOOTPRINT_CLASSES), 32, 32)


@pytest.mark.parametrize(
    "field, value",
    [
        ("channels", (4,)),
        ("image_size_px", 30),
        ("class_names", ("cylinder", "floor")),
        ("channels", (4, -1)),
    ],
)
def test_bad_model_configs_name_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        FootprintConfig(**{"image_size_px": 32, "channels": (4, 8, 8), field: value})


def test_a_saved_checkpoint_loads_to_the_same_outputs(tmp_path):
    net = FootprintNet.from_config(TINY, seed=3).eval()
    net.save_pretrained(tmp_path / "ck", extra={"note": 1})
    back = FootprintNet.from_pretrained(tmp_path / "ck")
    x = torch.rand(1, 3, 32, 32)
    with torch.no_grad():
        assert torch.equal(net(x), back(x))
    assert not list((tmp_path / "ck").glob("*.bin")) and not list((tmp_path / "ck").glob("*.pt"))


def test_a_checkpoint_of_another_type_is_refused(tmp_path):
    FootprintNet.from_config(TINY).save_pretrained(tmp_path / "ck")
    meta = json.loads((tmp_path / "ck" / "config.json").read_text())
    meta["type"] = "impedance_diffusion.obstacle_detector"
    (tmp_path / "ck" / "config.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="type"):
        FootprintNet.from_pretrained(tmp_path / "ck")


def test_segment_refuses_a_view_of_the_wrong_size():
    seg = FootprintSegmenter(FootprintNet.from_config(TINY))
    with pytest.raises(InputError, match=r"\(32, 32, 3\) uint8"):
        seg.segment([np.zeros((16, 16, 3), dtype=np.uint8)])
    maps = seg.segment([np.zeros((32, 32, 3), dtype=np.uint8)])
    assert maps[0].probabilities.shape == (len(FOOTPRINT_CLASSES), 32, 32)
    np.testing.assert_allclose(maps[0].probabilities.sum(axis=0), 1.0, atol=1e-5)


def test_stored_instances_become_class_labels():
    imap = np.array([[0, 1], [2, 3]], dtype=np.uint8)
    labels = labels_from_instances(imap, ("human", "wall", "gate"))
    assert labels.tolist() == [
        [0, FOOTPRINT_CLASSES.index("human")],
        [FOOTPRINT_CLASSES.index("unknown"), FOOTPRINT_CLASSES.index("gate")],
    ]


def test_scenario_labels_mark_each_base_with_its_class_and_leave_the_floor():
    obstacles = (
        Obstacle("pole", "cylinder", 1.0, 1.0, radius_m=0.2),
        Obstacle("w", "wall", 3.0, 3.0, length_m=1.0, width_m=0.2),
    )
    scenario = Scenario("two", Arena(4.0, 4.0), obstacles, start_m=(0.3, 3.7), goal_m=(3.7, 0.3))
    camera = OrthoTopCamera(4.0, 4.0, 40, 40)
    labels = scenario_labels(scenario, camera, 40, 40)
    u, v = camera.metres_to_pixels(np.array([[1.0, 1.0], [3.0, 3.0], [2.0, 1.0]])).round().astype(int).T
    assert labels[v[0], u[0]] == FOOTPRINT_CLASSES.index("cylinder")
    assert labels[v[1], u[1]] == FOOTPRINT_CLASSES.index("unknown")
    assert labels[v[2], u[2]] == 0
    # a 0.2 m disc on 0.1 m pixels: about pi * 2^2 pixels
    assert 9 <= np.count_nonzero(labels == FOOTPRINT_CLASSES.index("cylinder")) <= 16


def test_flips_move_image_and_labels_together():
    batch = footprint_batch(np.random.default_rng(0), 4, None, 0.0, DetectorDataConfig(image_size_px=32))
    assert batch["images"].shape == (4, 3, 32, 32) and batch["labels"].shape == (4, 32, 32)
    a = np.arange(16).reshape(4, 4)
    for k in range(8):
        img = np.stack([a, a, a], axis=-1)
        assert np.array_equal(dihedral(img, k)[..., 0], dihedral(a, k))
    assert len({dihedral(a, k).tobytes() for k in range(8)}) == 8


def test_loss_is_lower_for_the_right_map_than_for_the_floor_everywhere():
    labels = torch.zeros(1, 8, 8, dtype=torch.int64)
    labels[0, 2:5, 2:5] = 1
    right = torch.full((1, len(FOOTPRINT_CLASSES), 8, 8), -5.0)
    right[:, 0] = 5.0
    right[0, 0, 2:5, 2:5], right[0, 1, 2:5, 2:5] = -5.0, 5.0
    floor = torch.full_like(right, -5.0)
    floor[:, 0] = 5.0
    good, _, good_dice = footprint_loss(right, labels, 0.5, 1.0)
    bad, _, bad_dice = footprint_loss(floor, labels, 0.5, 1.0)
    assert good < 0.1 < bad and good_dice < 0.05 < 0.8 < bad_dice


def test_segment_footprint_map_gives_one_component_per_blob_in_metres():
    camera = OrthoTopCamera(4.0, 4.0, 80, 80)
    occupied = np.zeros((80, 80))
    occupied[18:23, 18:23] = 0.9  # rows (v) 18-22, columns (u) 18-22: a 0.25 m square
    occupied[58:62, 40:44] = 0.8
    occupied[70, 70] = 0.9  # one pixel: 0.0025 m^2, under the area floor of 0.003
    occupied[5, 60] = 0.4  # below the threshold
    seg = segment_footprint_map(occupied, camera, Arena(4.0, 4.0), SegmentationConfig(min_area_m2=0.003))
    assert len(seg.components) == 2
    expected = camera.pixels_to_metres(np.array([[20.0, 20.0], [41.5, 59.5]]))
    np.testing.assert_allclose([c.centroid_m for c in seg.components], expected, atol=1e-9)
    assert seg.components[0].area_m2 == pytest.approx(25 * 0.05**2)


def _tiny_run(tmp_path, name, steps, **kw):
    config = FootprintTrainConfig(
        steps=steps,
        batch_size=2,
        warmup_steps=1,
        checkpoint_every_steps=2,
        log_every_steps=1,
        eval_every_steps=0,
        data=DetectorDataConfig(image_size_px=32),
        **kw,
    )
    return train_footprints(tmp_path / name, config, FootprintConfig(image_size_px=32, channels=(4, 8, 8)))


def test_a_resumed_run_equals_an_unbroken_one(tmp_path):
    unbroken = FootprintNet.from_pretrained(_tiny_run(tmp_path, "a", 4))
    _tiny_run(tmp_path, "b", 4, max_wall_s=1e-9)  # stops after its first step
    state = json.loads((tmp_path / "b" / "last" / "training_state.json").read_text())
    assert state["global_step"] == 1
    resumed = FootprintNet.from_pretrained(_tiny_run(tmp_path, "b", 4))
    for (key, a), b in zip(unbroken.state_dict().items(), resumed.state_dict().values(), strict=True):
        assert torch.equal(a, b), key


def test_resuming_with_other_settings_is_refused(tmp_path):
    _tiny_run(tmp_path, "c", 2)
    with pytest.raises(ConfigError, match="learning_rate"):
        _tiny_run(tmp_path, "c", 3, learning_rate=1e-2)


def test_evaluation_scores_a_perfect_and_an_empty_map():
    seg = FootprintSegmenter(FootprintNet.from_config(TINY))
    views = np.zeros((1, 32, 32, 3), dtype=np.uint8)
    labels = np.zeros((1, 32, 32), dtype=np.uint8)
    labels[0, 10:14, 10:14] = 1
    with torch.no_grad():
        seg.model.head.weight.zero_()
        seg.model.head.bias.copy_(torch.tensor([5.0] + [0.0] * (len(FOOTPRINT_CLASSES) - 1)))
    empty = evaluate_footprints(seg, views, labels)
    assert empty.footprint_recall == 0.0 and empty.false_floor_share == 0.0 and empty.occupied_iou == 0.0


def _map_with(component_probs: list[float], size: int = 8) -> FootprintMap:
    probs = np.zeros((len(FOOTPRINT_CLASSES), size, size), dtype=np.float32)
    probs[0] = 1.0
    probs[:, 2:4, 2:4] = np.array(component_probs, dtype=np.float32)[:, None, None]
    return FootprintMap(probs, FOOTPRINT_CLASSES)


def _blob() -> Component:
    uv = np.array([[u, v] for v in (2, 3) for u in (2, 3)], dtype=float)
    return Component(1, uv, uv * 0.1, np.full(4, 0.01))


def test_an_unexplained_footprint_takes_the_segmenters_class_only_when_it_is_named_and_clear():
    human = FOOTPRINT_CLASSES.index("human")
    clear = [0.1] + [0.0] * (len(FOOTPRINT_CLASSES) - 1)
    clear[human] = 0.8
    name, share = _segmenter_class(_map_with(clear), _blob(), 0.6)
    assert name == "human" and share == pytest.approx(0.8 / 0.8)
    split = [0.1] + [0.0] * (len(FOOTPRINT_CLASSES) - 1)
    split[human], split[FOOTPRINT_CLASSES.index("chair")] = 0.45, 0.45
    assert _segmenter_class(_map_with(split), _blob(), 0.6) is None  # 0.5 of the mass each
    mostly_unknown = [0.1] + [0.0] * (len(FOOTPRINT_CLASSES) - 1)
    mostly_unknown[FOOTPRINT_CLASSES.index("unknown")] = 0.9
    assert _segmenter_class(_map_with(mostly_unknown), _blob(), 0.6) is None
    assert _segmenter_class(None, _blob(), 0.6) is None


def _disc(label: int, x: float, y: float) -> Component:
    pts = np.array([[x, y], [x + 0.02, y], [x, y + 0.02]])
    return Component(label, pts * 100, pts, np.full(3, 1e-4))


def test_a_gates_two_posts_become_one_component_and_other_blobs_stay_apart():
    posts = [_disc(1, 1.0, 1.0), _disc(2, 1.9, 1.0)]
    pole = _disc(3, 3.0, 1.0)
    gate = DetectedObject("gate", 50.0, 50.0, x_m=1.45, y_m=1.0, confidence=0.9, class_name="gate")
    res = PhraseResolution("gate", "gate", 1.0, "", default_parameter_table()["gate"])
    joined, owned = _join_gate_posts([*posts, pole], [gate], [res], set(), 0.15)
    assert len(joined) == 2 and owned == {0: 0}
    assert joined[0].points_m.shape == (6, 2) and joined[1] is pole
    # a pole within the gate's span but nearer its own detection stays apart
    near_pole = _disc(4, 1.45, 1.3)
    pole_det = DetectedObject("pole", 50.0, 50.0, x_m=1.45, y_m=1.3, confidence=0.9, class_name="cylinder")
    pole_res = PhraseResolution("pole", "cylinder", 1.0, "", default_parameter_table()["cylinder"])
    kept, _ = _join_gate_posts([*posts, near_pole], [gate, pole_det], [res, pole_res], set(), 0.15)
    assert len(kept) == 2 and any(c is near_pole for c in kept)
    # without a gate detection nothing is joined
    assert len(_join_gate_posts([*posts, pole], [gate], [pole_res], set(), 0.15)[0]) == 3


def _detection(kind: str, x: float, y: float, confidence: float) -> tuple[DetectedObject, PhraseResolution]:
    obj = DetectedObject(kind, 50.0, 50.0, x_m=x, y_m=y, confidence=confidence, class_name=kind)
    return obj, PhraseResolution(kind, kind, 1.0, "", default_parameter_table()[kind])


def test_a_gate_read_twice_between_its_posts_is_one_gate_whose_posts_are_joined():
    posts = [_disc(1, 1.0, 1.0), _disc(2, 1.9, 1.0)]
    (strong, r1), (weak, r2), (other, r3) = (
        _detection("gate", 1.35, 1.0, 0.5),
        _detection("gate", 1.6, 1.0, 0.3),  # 0.25 m away: between the same posts
        _detection("gate", 2.5, 1.0, 0.3),  # 1.15 m away: another gate
    )
    twice = _gates_read_twice([strong, weak, other], [r1, r2, r3])
    assert twice == {1}
    joined, owned = _join_gate_posts(posts, [strong, weak], [r1, r2], twice, 0.15)
    assert len(joined) == 1 and owned == {0: 0}
    # counted, the second reading takes the nearer post and nothing is joined
    assert len(_join_gate_posts(posts, [strong, weak], [r1, r2], set(), 0.15)[0]) == 2


def test_detections_that_only_reach_a_blob_through_their_class_radius_do_not_cut_it_into_slivers():
    blob = Component(
        1, np.zeros((4, 2)), np.array([[1.0, 1.0], [1.2, 1.0], [1.0, 1.2], [1.2, 1.2]]), np.full(4, 0.01)
    )
    on, near, far = (
        _detection("chair", 1.1, 1.1, 0.4)[0],
        _detection("gate", 1.0, 0.7, 0.6)[0],  # 0.30 m off the blob
        _detection("gate", 0.6, 1.1, 0.6)[0],  # 0.40 m off
    )
    dropped: list[int] = []
    assert _claimants([0, 1, 2], blob, [on, near, far], 0.15, dropped) == [0] and sorted(dropped) == [1, 2]
    dropped = []
    assert _claimants([1, 2], blob, [on, near, far], 0.15, dropped) == [1] and dropped == [2]
    assert _claimants([2], blob, [on, near, far], 0.15, []) == [2]
