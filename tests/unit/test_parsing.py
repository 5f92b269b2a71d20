"""VLM output parsing (Molmo pointing tags, JSON, free text), perception data types, the Molmo reader."""

import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import math
from pathlib import Path

import numpy as np
import pytest

from impedance_diffusion.errors import ConfigError, ImpedanceDiffusionError, InputError
from impedance_diffusion.perception.base import (
    DetectedObject,
    SceneDescription,
    SceneReader,
    check_image,
    percent_to_pixel,
)
from impedance_diffusion.perception.molmo import MolmoConfig, MolmoReader
from impedance_diffusion.perception.parsing import (
    extract_json,
    parse_json_objects,
    parse_molmo_points,
    parse_vlm_answer,
    strip_point_tags,
)
from impedance_diffusion.text import split_object_phrases

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "vlm"
W, H = 200, 100


def fixture(name: str) -> str:
    return (FIXTURES / name).read_text(encoding="utf-8")


# --- coordinates ------------------------------------------------------------------------------------------


def test_percent_to_pixel_maps_edges_and_centre():
    assert percent_to_pixel(0.0, 0.0, W, H) == (-0.5, -0.5)
    assert percent_to_pixel(100.0, 100.0, W, H) == (W - 0.5, H - 0.5)
    assert percent_to_pixel(50.0, 50.0, W, H) == (99.5, 49.5)  # centre between the two middle pixels


# --- Molmo pointing ----------------------------------------------------------------------------------------


def test_single_point_tag():
    (obj,) = parse_molmo_points(fixture("molmo_point_single.txt"), W, H)
    assert obj.class_text == "chair"
    assert obj.u_px == pytest.approx(0.615 * W - 0.5)
    assert obj.v_px == pytest.approx(0.406 * H - 0.5)
    assert obj.x_m is None and obj.confidence == 1.0


def test_points_tag_gives_one_object_per_coordinate_pair_in_order():
    objects = parse_molmo_points(fixture("molmo_points_multi.txt"), W, H)
    assert [o.class_text for o in objects] == ["cylinders"] * 3
    expected_u = [0.12 * W - 0.5, 0.453 * W - 0.5, 0.801 * W - 0.5]
    assert [o.u_px for o in objects] == pytest.approx(expected_u)
    assert [o.v_px for o in objects] == pytest.approx([0.305 * H - 0.5, 0.31 * H - 0.5, 0.299 * H - 0.5])


def test_points_in_a_description_and_tag_stripping():
    text = fixture("molmo_described.txt")
    objects = parse_molmo_points(text, W, H)
    assert [o.class_text for o in objects] == ["person", "red chairs", "red chairs"]
    assert objects[0].position_px == pytest.approx((0.2 * W - 0.5, 0.7 * H - 0.5))
    stripped = strip_point_tags(text)
    assert "<" not in stripped and ">" not in stripped
    assert stripped.startswith(
        "The drone arena contains a person standing near the bottom left and two red chairs"
    )


def test_malformed_tags_are_skipped_without_raising():
    objects = parse_molmo_points(fixture("molmo_malformed.txt"), W, H)
    labels = [o.class_text for o in objects]
    # out of range (x=140), missing y, non-numeric x, NaN x and the unterminated tag are skipped
    assert labels == ["trolley", "person", "gates", "object"]
    trolley, person, gate, unnamed = objects
    assert trolley.position_px == pytest.approx((0.25 * W - 0.5, 0.75 * H - 0.5))  # upper-case, single quotes
    assert person.position_px == pytest.approx(
        (0.105 * W - 0.5, 0.9 * H - 0.5)
    )  # bare values, no closing tag
    assert gate.position_px == pytest.approx((0.05 * W - 0.5, 0.05 * H - 0.5))
    assert unnamed.position_px == pytest.approx((99.5, 49.5))
    assert all(-0.5 <= o.u_px <= W - 0.5 and -0.5 <= o.v_px <= H - 0.5 for o in objects)


def test_no_tags_no_objects():
    assert parse_molmo_points("I see two chairs and a person.", W, H) == []
    assert parse_molmo_points("", W, H) == []


# --- JSON answers ------------------------------------------------------------------------------------------


def test_extract_json_prefers_fenced_block_and_tolerates_prose():
    assert extract_json('Here:\n```json\n{"a": 1}\n```\nand {"b": 2}') == {"a": 1}
    assert extract_json('The result is [{"name": "chair"}] as requested.') == [{"name": "chair"}]
    assert extract_json("no json {here: at all") is None
    assert extract_json("") is None


def test_json_objects_shapes_and_units():
    data = {
        "description": "a scene",
        "obstacles": [
            {"name": "chair", "x": 50, "y": 50},
            {"label": "pole", "point": [0, 100]},
            {"class": "gate", "center": {"x": "25%", "y": "75"}},
            {"name": "far away", "x": 150, "y": 10},
            {"type": "person"},
            "trolley",
            {"x": 10, "y": 10},
            {"name": "box", "x": 10, "y": 10, "confidence": 3.0},
        ],
    }
    objects, unplaced, description = parse_json_objects(data, W, H)
    assert description == "a scene"
    assert [o.class_text for o in objects] == ["chair", "pole", "gate", "box"]
    assert objects[0].position_px == pytest.approx((99.5, 49.5))
    assert objects[1].position_px == pytest.approx((-0.5, H - 0.5))
    assert objects[2].position_px == pytest.approx((0.25 * W - 0.5, 0.75 * H - 0.5))
    assert objects[3].confidence == 1.0  # clipped into [0, 1]
    assert unplaced == ["far away", "person", "trolley"]


def test_json_normalized_and_pixel_coordinates():
    objects, _, _ = parse_json_objects([{"name": "a", "x": 0.5, "y": 0.25}], W, H, coordinates="normalized")
    assert objects[0].position_px == pytest.approx((99.5, 24.5))
    objects, unplaced, _ = parse_json_objects(
        [{"name": "a", "x": 10, "y": 20}, {"name": "b", "x": 250, "y": 20}], W, H, coordinates="pixels"
    )
    assert objects[0].position_px == (10.0, 20.0)
    assert unplaced == ["b"]
    with pytest.raises(ValueError):
        parse_json_objects([], W, H, coordinates="inches")


def test_parse_vlm_answer_routes_each_shape():
    answer = parse_vlm_answer(fixture("molmo_described.txt"), W, H)
    assert len(answer.objects) == 3 and "two red chairs" in answer.free_text
    answer = parse_vlm_answer(
        '{"description": "one gate", "obstacles": [{"name": "gate", "x": 1, "y": 2}]}', W, H
    )
    assert [o.class_text for o in answer.objects] == ["gate"] and answer.free_text == "one gate"
    answer = parse_vlm_answer("A person and a chair.", W, H)
    assert answer.objects == () and answer.free_text == "A person and a chair."
    answer = parse_vlm_answer('{"unrelated": true} then a pole', W, H)  # JSON without obstacles: free text
    assert answer.objects == () and answer.free_text.endswith("then a pole")


# --- free text -> object phrases ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("two chairs and a person near the gate", [("two chairs", 2), ("a person", 1), ("the gate", None)]),
        (
            "The image shows a red cylinder, a blue chair and a shopping cart.",
            [("a red cylinder", 1), ("a blue chair", 1), ("a shopping cart", 1)],
        ),
        ("There are 3 poles; one gate", [("3 poles", 3), ("one gate", 1)]),
        (
            "Obstacles present: 1. a blue cylinder 2. a black chair",
            [("a blue cylinder", 1), ("a black chair", 1)],
        ),
        ("- red cylinder\n- person", [("red cylinder", None), ("person", None)]),
        ("a blue and white cylinder next to a chair", [("a blue and white cylinder", 1), ("a chair", 1)]),
        ("There are three red cylinders and no people in the image.", [("three red cylinders", 3)]),
        ("A single red cylinder in the top left corner.", [("A single red cylinder", 1)]),
        ("an arch with a pedestrian behind it", [("an arch", 1), ("a pedestrian", 1)]),
        ("a cart with a wire basket", [("a cart with a wire basket", 1)]),
        ("a 2.5 m tall pole", [("a 2.5 m tall pole", 1)]),
        ("The drones are at the bottom; several obstacles; the white background is empty.", []),
        ("", []),
    ],
)
def test_split_object_phrases(text, expected):
    assert [(p.text, p.count) for p in split_object_phrases(text)] == expected


# --- data types --------------------------------------------------------------------------------------------


def test_detected_object_validation():
    with pytest.raises(InputError, match="u_px"):
        DetectedObject("chair", math.nan, 1.0)
    with pytest.raises(InputError, match="confidence"):
        DetectedObject("chair", 1.0, 1.0, confidence=1.5)
    with pytest.raises(InputError, match="x_m/y_m"):
        DetectedObject("chair", 1.0, 1.0, x_m=0.5)
    with pytest.raises(InputError, match="class_text"):
        DetectedObject("  ", 1.0, 1.0)
    with pytest.raises(InputError, match="box_px"):
        DetectedObject("chair", 1.0, 1.0, box_px=(5.0, 0.0, 1.0, 2.0))
    obj = DetectedObject("chair", np.float32(3), 4, box_px=(0, 0, 6, 8), class_name="chair")
    assert isinstance(obj.u_px, float) and obj.box_px == (0.0, 0.0, 6.0, 8.0)


def test_scene_description_metric_positions():
    scene = SceneDescription(
        objects=(DetectedObject("a", 10.0, 20.0), DetectedObject("b", 0.0, 0.0)), free_text=""
    )
    metric = scene.with_metric_positions(lambda uv: uv * np.array([0.01, -0.01]))
    assert [(o.x_m, o.y_m) for o in metric.objects] == [(0.1, -0.2), (0.0, -0.0)]
    assert scene.objects[0].x_m is None  # the original is unchanged
    with pytest.raises(InputError):
        scene.with_metric_positions(lambda uv: uv[:1])
    with pytest.raises(InputError):
        SceneDescription(objects=("chair",), free_text="")


def test_check_image():
    check_image(np.zeros((4, 5, 3), np.uint8))
    for bad in (
        np.zeros((4, 5), np.uint8),
        np.zeros((4, 5, 3), np.float32),
        np.zeros((0, 5, 3), np.uint8),
        [1],
    ):
        with pytest.raises(InputError):
            check_image(bad)


# --- Molmo reader ------------------------------------------------------------------------------------------

REV = "0123456789abcdef0123456789abcdef01234567"


def test_molmo_requires_trust_and_a_pinned_revision(tmp_path):
    with pytest.raises(ConfigError, match="trust_remote_code"):
        MolmoReader(MolmoConfig(revision=REV))
    with pytest.raises(ConfigError, match="revision"):
        MolmoReader(MolmoConfig(trust_remote_code=True))
    with pytest.raises(ConfigError, match="revision"):
        MolmoReader(MolmoConfig(trust_remote_code=True, revision="main"))
    MolmoReader(MolmoConfig(trust_remote_code=True, revision=REV))  # constructing loads nothing
    MolmoReader(MolmoConfig(model_id=str(tmp_path), trust_remote_code=True))  # a local folder needs no pin
    with pytest.raises(ConfigError, match="mode"):
        MolmoConfig(mode="chat")
    with pytest.raises(ConfigError, match="max_new_tokens"):
        MolmoConfig(max_new_tokens=0)


def test_molmo_without_weights_or_gpu_fails_clearly_and_never_downloads(tmp_path):
    reader = MolmoReader(MolmoConfig(trust_remote_code=True, revision=REV, cache_dir=str(tmp_path)))
    with pytest.raises(ImpedanceDiffusionError, match="GPU|local files|vlm"):
        reader.read(np.zeros((8, 8, 3), np.uint8))
    assert not any(tmp_path.iterdir())  # nothing was fetched into the cache


def test_molmo_reader_with_an_injected_generator():
    prompts = []

    def generate(image, prompt):
        prompts.append(prompt)
        assert image.size == (W, H)
        if "Point" in prompt:
            return fixture("molmo_points_multi.txt")
        return "The arena has three cylinders on the white background."

    reader = MolmoReader(MolmoConfig(), generate=generate)
    assert isinstance(reader, SceneReader)
    scene = reader.read(np.zeros((H, W, 3), np.uint8))
    assert prompts[0].startswith("Analyze the drone arena image") and "Point" in prompts[1]
    assert scene.reader == "molmo" and scene.image_size == (W, H)
    assert scene.class_texts == ("cylinders",) * 3
    assert scene.free_text == "The arena has three cylinders on the white background."
    assert "[describe]" in scene.raw_response and "[point]" in scene.raw_response

    describe_only = MolmoReader(
        MolmoConfig(mode="describe"), generate=lambda im, p: fixture("molmo_described.txt")
    )
    scene = describe_only.read(np.zeros((H, W, 3), np.uint8))
    assert scene.class_texts == (
        "person",
        "red chairs",
        "red chairs",
    )  # points inside the description are used

    with pytest.raises(ImpedanceDiffusionError):
        MolmoReader(MolmoConfig(), generate=lambda im, p: None).read(np.zeros((H, W, 3), np.uint8))
    with pytest.raises(InputError):
        reader.read(np.zeros((H, W), np.uint8))
