"""The embedded obstacle detector: targets and decoding, training, checkpoints, the shipped reader."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image
from safetensors.torch import load_file

from impedance_diffusion.assets import DETECTOR_CHECKPOINT
from impedance_diffusion.errors import CheckpointError, ConfigError, InputError
from impedance_diffusion.perception.base import SceneReader
from impedance_diffusion.perception.detector_data import (
    DetectorDataConfig,
    batch_rng,
    encode_targets,
    ground_truth,
    render_sample,
)
from impedance_diffusion.perception.detector_eval import (
    DetectionScorer,
    DetectorEvalConfig,
    check_scenarios,
    evaluate_detector,
    evaluate_thresholds,
    match_detections,
)
from impedance_diffusion.perception.detector_model import (
    CHECKPOINT_TYPE,
    DETECTOR_CLASSES,
    DecodeConfig,
    DetectorConfig,
    ObstacleDetector,
    decode_detections,
)
from impedance_diffusion.perception.detector_train import (
    DetectorTrainConfig,
    _dihedral,
    focal_loss,
    train_detector,
)
from impedance_diffusion.perception.embedded import EmbeddedReader, describe_counts, to_rgb_uint8
from impedance_diffusion.world.camera import OrthoTopCamera
from impedance_diffusion.world.render import render_topview
from impedance_diffusion.world.scenario_io import load_scenario

PAPER_SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios" / "paper"
TINY = DetectorConfig(image_size_px=32, channels=(8, 16), head_channels=8)
TINY_DATA = DetectorDataConfig(image_size_px=32, floorplan_fraction=0.0)
TINY_RUN = DetectorTrainConfig(
    steps=4,
    batch_size=4,
    warmup_steps=0,
    learning_rate=1e-2,
    checkpoint_every_steps=100,
    log_every_steps=1,
    eval_every_steps=0,
    eval_images=4,
    progress=False,
    data=TINY_DATA,
)


pytestmark = pytest.mark.usefixtures("one_thread")


@pytest.fixture(scope="module")
def reader(one_thread) -> EmbeddedReader:
    return EmbeddedReader.from_pretrained()


def _paper(name: str):
    scenario = load_scenario(PAPER_SCENARIOS / f"{name}.yaml")
    return scenario, OrthoTopCamera(scenario.arena.width_m, scenario.arena.height_m, 128, 128)


# --- configuration ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: DetectorConfig(output_stride=3), "output_stride"),
        (lambda: DetectorConfig(image_size_px=100), "image_size_px"),
        (lambda: DetectorConfig(class_names=("a", "a")), "class_names"),
        (lambda: DetectorConfig(channels=()), "channels"),
        (lambda: DecodeConfig(score_threshold=1.0), "score_threshold"),
        (lambda: DecodeConfig(peak_kernel_cells=2), "peak_kernel_cells"),
        (lambda: DetectorDataConfig(random_colour_prob=1.5), "random_colour_prob"),
        (lambda: DetectorTrainConfig(batch_size=3, views_per_render=2), "batch_size"),
        (lambda: DetectorTrainConfig(views_per_render=9, batch_size=18), "views_per_render"),
    ],
)
def test_configs_reject_bad_values(make, field):
    with pytest.raises(ConfigError, match=field):
        make()


# --- targets, decoding, flips -----------------------------------------------------------------------


def test_ground_truth_gate_centre_is_between_the_posts():
    scenario, camera = _paper("e1_a")
    cls, px, m, radii = ground_truth(scenario, camera)
    gate = next(o for o in scenario.obstacles if o.kind == "gate")
    assert [DETECTOR_CLASSES[c] for c in cls] == ["gate", "cylinder"]
    np.testing.assert_allclose(m[0], gate.gate_post_centres_m().mean(axis=0), atol=1e-12)
    # 3.5 m over 128 px: the 0.8 m gate (bounding radius 0.5 m) is 18.3 px across from its centre
    assert radii[0] == pytest.approx(0.5 * 128 / 3.5)
    np.testing.assert_allclose(px, camera.metres_to_pixels(m))


def test_encoded_targets_decode_back_to_the_exact_centres():
    samples = [render_sample(batch_rng(3, k), DetectorDataConfig()) for k in range(3)]
    enc = encode_targets(samples, 5, 4)
    assert enc["images"].shape == (3, 3, 128, 128) and enc["heat"].shape == (3, 5, 32, 32)
    assert float(enc["images"].max()) <= 1.0
    heat = enc["heat"].clamp(1e-6, 1 - 1e-6)
    logits = torch.log(heat / (1 - heat))
    decoded = decode_detections(logits, enc["offset"], 4, DecodeConfig(score_threshold=0.999))
    for sample, det in zip(samples, decoded, strict=True):
        order_gt, order_det = np.lexsort(sample.centres_px.T), np.lexsort(det.centres_px.T)
        np.testing.assert_array_equal(det.class_ids[order_det], sample.class_ids[order_gt])
        np.testing.assert_allclose(det.centres_px[order_det], sample.centres_px[order_gt], atol=1e-4)


def test_decode_keeps_one_class_per_peak_and_applies_threshold():
    logits = torch.full((1, 5, 8, 8), -10.0)
    logits[0, 1, 2, 3] = 3.0  # chair at cell (u=3, v=2)
    logits[0, 4, 2, 3] = 1.0  # weaker human at the same cell: suppressed
    logits[0, 4, 2, 4] = 0.5  # neighbour of a stronger peak: suppressed
    logits[0, 3, 6, 6] = -0.5  # below threshold 0.5 (sigmoid 0.38)
    offsets = torch.zeros((1, 2, 8, 8))
    offsets[0, :, 2, 3] = torch.tensor([0.25, -0.5])
    det = decode_detections(logits, offsets, 4, DecodeConfig(score_threshold=0.5))[0]
    assert det.class_ids.tolist() == [1]
    np.testing.assert_allclose(det.centres_px, [[(3 + 0.25 + 0.5) * 4 - 0.5, (2 - 0.5 + 0.5) * 4 - 0.5]])
    assert det.scores[0] == pytest.approx(1 / (1 + np.exp(-3.0)))


@pytest.mark.parametrize("k", range(8))
def test_dihedral_views_move_pixels_and_centres_together(k):
    image = np.zeros((16, 16, 3), dtype=np.uint8)
    image[5, 2] = 255  # row 5, column 2: (u, v) = (2, 5)
    out, uv = _dihedral(image, np.array([[2.0, 5.0]]), k)
    v, u = np.argwhere(out[:, :, 0] == 255)[0]
    assert (u, v) == (uv[0, 0], uv[0, 1])


# --- training ---------------------------------------------------------------------------------------


def test_tiny_training_run_decreases_the_loss(tmp_path):
    run = DetectorTrainConfig(**{**TINY_RUN.__dict__, "steps": 30, "learning_rate": 2e-2})
    result = train_detector(tmp_path, run, TINY)
    rows = (tmp_path / "metrics.csv").read_text().splitlines()[1:]
    losses = [float(r.split(",")[1]) for r in rows]
    assert len(losses) == 30 and result.global_step == 30
    assert np.mean(losses[-5:]) < 0.6 * np.mean(losses[:5])
    assert (result.final_dir / "model.safetensors").is_file()
    assert json.loads((tmp_path / "final" / "config.json").read_text())["extra"]["global_step"] == 30


def test_interrupted_training_resumes_to_the_same_weights(tmp_path):
    whole = train_detector(tmp_path / "whole", TINY_RUN, TINY)
    cut = DetectorTrainConfig(**{**TINY_RUN.__dict__, "max_wall_s": 1e-9})
    first = train_detector(tmp_path / "cut", cut, TINY)
    assert first.global_step == 1
    resumed = train_detector(tmp_path / "cut", TINY_RUN, TINY)
    assert resumed.global_step == 4
    a, b = (
        load_file(str(whole.final_dir / "model.safetensors")),
        load_file(str(resumed.final_dir / "model.safetensors")),
    )
    assert all(torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(ConfigError, match="learning_rate"):
        train_detector(
            tmp_path / "cut", DetectorTrainConfig(**{**TINY_RUN.__dict__, "learning_rate": 1e-3}), TINY
        )


# --- checkpoints ------------------------------------------------------------------------------------


def test_checkpoint_round_trip_and_corruption(tmp_path):
    model = ObstacleDetector.from_config(TINY, seed=1)
    folder = model.save_pretrained(tmp_path / "ok", decode=DecodeConfig(score_threshold=0.4))
    meta = json.loads((folder / "config.json").read_text())
    assert meta["type"] == CHECKPOINT_TYPE and meta["decode"]["score_threshold"] == 0.4
    loaded = EmbeddedReader.from_pretrained(folder)
    assert loaded.decode.score_threshold == 0.4
    x = torch.rand(1, 3, 32, 32)
    with torch.no_grad():
        assert torch.equal(model.eval()(x)[0], loaded.model(x)[0])

    with pytest.raises(CheckpointError, match="does not exist"):
        ObstacleDetector.from_pretrained(tmp_path / "missing")
    bad_weights = shutil.copytree(folder, tmp_path / "bad_weights")
    (bad_weights / "model.safetensors").write_bytes(b"\x00garbage" * 10)
    with pytest.raises(CheckpointError, match="cannot read weights"):
        EmbeddedReader.from_pretrained(bad_weights)
    bad_json = shutil.copytree(folder, tmp_path / "bad_json")
    (bad_json / "config.json").write_text("{not json")
    with pytest.raises(CheckpointError, match="not valid JSON"):
        ObstacleDetector.from_pretrained(bad_json)
    other = shutil.copytree(folder, tmp_path / "other")
    (other / "config.json").write_text(json.dumps({**meta, "model": {**meta["model"], "channels": [8, 32]}}))
    with pytest.raises(CheckpointError, match="shape"):
        ObstacleDetector.from_pretrained(other)
    no_weights = shutil.copytree(folder, tmp_path / "no_weights")
    (no_weights / "model.safetensors").unlink()
    with pytest.raises(CheckpointError, match="missing model.safetensors"):
        ObstacleDetector.from_pretrained(no_weights)


def test_shipped_checkpoint_is_small_and_safetensors_only():
    files = sorted(p.name for p in DETECTOR_CHECKPOINT.iterdir())
    assert files == ["config.json", "model.safetensors"]
    assert sum(p.stat().st_size for p in DETECTOR_CHECKPOINT.iterdir()) < 5 * 2**20


# --- the shipped reader -----------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["e1_a", "e3_b", "e4_a", "e6_a", "e7_a"])
def test_shipped_reader_finds_paper_obstacles(reader, name):
    scenario, camera = _paper(name)
    scene = EmbeddedReader(reader.model, reader.decode, camera).read(render_topview(scenario, camera))
    assert isinstance(reader, SceneReader) and scene.reader == "embedded"
    assert sorted(scene.class_texts) == sorted(o.kind for o in scenario.obstacles)
    for obstacle in scenario.obstacles:
        near = min(scene.objects, key=lambda d: np.hypot(d.x_m - obstacle.x_m, d.y_m - obstacle.y_m))
        assert near.class_name == near.class_text == obstacle.kind
        assert np.hypot(near.x_m - obstacle.x_m, near.y_m - obstacle.y_m) < 0.1
        assert 0.3 <= near.confidence <= 1.0


def test_all_paper_scenarios_give_the_right_classes(reader):
    checks = check_scenarios(reader, sorted(PAPER_SCENARIOS.glob("e*.yaml")))
    assert len(checks) == 20
    assert [c.name for c in checks if not c.classes_ok] == []
    assert max(c.max_error_m for c in checks) < 0.1


def test_free_text_summarises_the_counts(reader):
    scenario, camera = _paper("e6_a")
    assert reader.read(render_topview(scenario, camera)).free_text == "4 cylinders and a person"
    assert describe_counts(["gate", "cylinder", "human", "cylinder"], DETECTOR_CLASSES) == (
        "2 cylinders, a gate and a person"
    )
    assert describe_counts(["human", "human", "human"]) == "3 people"
    assert describe_counts([]) == "no obstacles"


def test_any_size_rgba_and_greyscale_inputs(reader):
    scenario = load_scenario(PAPER_SCENARIOS / "e4_a.yaml")
    # 200 x 150 pixels over the 3.5 x 3.5 m arena: the reader must map positions back to this image
    camera = OrthoTopCamera(3.5, 3.5, 200, 150)
    image = render_topview(scenario, camera)
    scene = EmbeddedReader(reader.model, reader.decode, camera).read(image)
    assert scene.image_size == (200, 150)
    assert sorted(scene.class_texts) == ["chair", "trolley"]
    for det in scene.objects:
        true = next(o for o in scenario.obstacles if o.kind == det.class_name)
        assert np.hypot(det.x_m - true.x_m, det.y_m - true.y_m) < 0.1
        true_uv = camera.metres_to_pixels(np.array([[true.x_m, true.y_m]]))[0]
        assert np.hypot(det.u_px - true_uv[0], det.v_px - true_uv[1]) < 0.1 / 3.5 * 200

    rgba = np.concatenate([image, np.full(image.shape[:2] + (1,), 255, np.uint8)], axis=2)
    assert reader.read(rgba).objects == reader.read(image).objects
    assert reader.read(Image.fromarray(image)).objects == reader.read(image).objects
    grey = np.asarray(Image.fromarray(image).convert("L"))
    for candidate in (grey, grey[:, :, None], grey.astype(np.float32) / 255.0):
        scene = reader.read(candidate)
        assert scene.image_size == (200, 150)
        assert all(-0.5 <= o.u_px <= 199.5 and -0.5 <= o.v_px <= 149.5 for o in scene.objects)
        assert all(o.x_m is None for o in scene.objects)


def test_transparent_pixels_become_white_and_bad_inputs_raise():
    rgba = np.zeros((2, 2, 4), dtype=np.uint8)
    rgba[0, 0] = (10, 20, 30, 255)
    out = to_rgb_uint8(rgba)
    assert out[0, 0].tolist() == [10, 20, 30] and out[1, 1].tolist() == [255, 255, 255]
    for bad in (
        np.zeros((4, 4, 2), np.uint8),
        np.zeros((4, 4, 3), np.int32),
        np.full((4, 4), 2.0),
        np.zeros((0, 4, 3), np.uint8),
        [[0, 1]],
    ):
        with pytest.raises(InputError):
            to_rgb_uint8(bad)


# --- evaluation -------------------------------------------------------------------------------------


def test_matching_is_one_to_one_and_gated():
    pred = np.array([[0.0, 0.0], [0.05, 0.0], [3.0, 3.0]])
    gt = np.array([[0.04, 0.0], [1.0, 1.0]])
    matches = match_detections(pred, gt, radius_m=0.25)
    assert matches == [(1, 0, pytest.approx(0.01))]


def test_scorer_counts_wrong_class_as_false_positive_and_negative():
    scorer = DetectionScorer(DETECTOR_CLASSES, 0.25)
    gt_m = np.array([[1.0, 1.0], [2.0, 2.0]])
    scorer.add(np.array([0, 3]), np.array([[1.02, 1.0], [2.0, 2.1]]), np.array([0, 4]), gt_m)
    res = scorer.result()
    assert (res.true_positives, res.false_positives, res.false_negatives) == (1, 1, 1)
    assert res.f1 == pytest.approx(0.5)
    assert res.per_class_f1["cylinder"] == 1.0 and res.per_class_f1["human"] == 0.0
    assert res.per_class_f1["chair"] == 1.0  # never present, never predicted
    assert res.mean_position_error_m == pytest.approx(0.02)
    assert res.confusion["human"]["gate"] == 1


def test_held_out_evaluation_and_threshold_sweep(reader):
    config = DetectorEvalConfig(num_images=12, batch_size=6, seed=5)
    sweep = evaluate_thresholds(reader, (0.1, reader.decode.score_threshold, 0.9), config)
    at_default = evaluate_detector(reader, config)
    assert sweep[reader.decode.score_threshold] == at_default
    counts = [sweep[t].num_detections for t in sorted(sweep)]
    assert counts[0] >= counts[1] >= counts[2]
    assert sweep[0.1].num_objects == at_default.num_objects > 12
    assert at_default.f1 > 0.9 and at_default.mean_position_error_m < 0.05


def test_class_loss_weight_scales_only_its_channel():
    torch.manual_seed(0)
    logits = torch.randn(2, 3, 8, 8)
    target = torch.zeros(2, 3, 8, 8)
    target[0, 1, 2, 3] = target[1, 2, 5, 5] = 1.0
    plain = focal_loss(logits, target)
    per_channel = [focal_loss(logits[:, c : c + 1], target[:, c : c + 1]) for c in range(3)]
    # the loss is normalised by all centres, so the channels' terms add up with weights 1, 1, 3
    centres = float((target >= 1).sum())
    terms = [float(t) * max(float((target[:, c] >= 1).sum()), 1) / centres for c, t in enumerate(per_channel)]
    weighted = focal_loss(logits, target, class_weights=torch.tensor([1.0, 1.0, 3.0]))
    assert float(plain) == pytest.approx(sum(terms), rel=1e-5)
    assert float(weighted) == pytest.approx(terms[0] + terms[1] + 3 * terms[2], rel=1e-5)


def test_class_loss_weights_are_validated():
    with pytest.raises(ConfigError, match="class_loss_weights"):
        DetectorTrainConfig(class_loss_weights=(("human", 0.0),))
    with pytest.raises(ConfigError, match="class_loss_weights"):
        train_detector("unused", DetectorTrainConfig(class_loss_weights=(("robot", 2.0),), steps=1))
