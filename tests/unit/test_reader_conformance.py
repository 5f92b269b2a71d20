"""One behavioural suite for every SceneReader: the embedded detector and readers replaying recorded VLM output.

The recorded readers are the real :class:`MolmoReader` and :class:`OpenAICompatReader` with only the model
call replaced by a recorded answer (``tests/fixtures/vlm``): the prompts, image checks, answer parsing and
pixel mapping all run as in production.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from impedance_diffusion.assets import paper_scenarios_dir
from impedance_diffusion.errors import ImpedanceDiffusionError
from impedance_diffusion.perception.base import SceneDescription
from impedance_diffusion.perception.embedded import EmbeddedReader
from impedance_diffusion.perception.molmo import MolmoConfig, MolmoReader
from impedance_diffusion.perception.openai_compat import OpenAICompatConfig, OpenAICompatReader
from impedance_diffusion.text import split_object_phrases
from impedance_diffusion.world.camera import OrthoTopCamera
from impedance_diffusion.world.render import render_topview
from impedance_diffusion.world.scenario_io import load_scenario

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "vlm"
SCENARIO = "e6_a"  # four cylinders and a person
W, H = 96, 72  # not square: a swapped (u, v) shows


def _recorded(name: str) -> str:
    return (FIXTURES / name).read_text(encoding="utf-8")


class RecordedEndpointReader(OpenAICompatReader):
    """The OpenAI-compatible reader whose endpoint answers with a recorded chat-completions reply."""

    def __init__(self, reply_file: str) -> None:
        super().__init__(OpenAICompatConfig(base_url="http://127.0.0.1:9/v1", model="recorded"))
        self.reply = json.loads(_recorded(reply_file))
        self.requests: list[dict[str, Any]] = []

    def _post(self, body: dict[str, Any]) -> Any:
        self.requests.append(body)
        return self.reply


def recorded_molmo(point_file: str, describe_file: str) -> MolmoReader:
    """The Molmo reader with a generator that replays one recorded answer per prompt."""
    config = MolmoConfig()
    answers = {config.point_prompt: _recorded(point_file), config.describe_prompt: _recorded(describe_file)}
    return MolmoReader(config, generate=lambda image, prompt: answers[prompt])


# name -> (factory, class texts expected on the test image; None: not fixed by the recording)
READERS: dict[str, tuple[Callable[[], Any], tuple[str, ...] | None]] = {
    "embedded": (EmbeddedReader.from_pretrained, ("cylinder",) * 4 + ("human",)),
    "molmo-points": (
        lambda: recorded_molmo("molmo_points_multi.txt", "molmo_described.txt"),
        ("cylinders",) * 3,
    ),
    "molmo-single": (lambda: recorded_molmo("molmo_point_single.txt", "molmo_described.txt"), ("chair",)),
    "molmo-malformed": (lambda: recorded_molmo("molmo_malformed.txt", "molmo_described.txt"), None),
    "openai-json": (
        lambda: RecordedEndpointReader("openai_json_reply.json"),
        ("person", "blue cylinder", "red cylinder"),
    ),
    "openai-parts": (lambda: RecordedEndpointReader("openai_parts_reply.json"), ("gate", "trolley")),
    "openai-points": (lambda: RecordedEndpointReader("openai_points_reply.json"), ("man", "poles", "poles")),
    "openai-text": (lambda: RecordedEndpointReader("openai_text_reply.json"), ()),
}

pytestmark = pytest.mark.usefixtures("one_thread")


def _scenario_view(name: str, width: int, height: int):
    scenario = load_scenario(paper_scenarios_dir() / f"{name}.yaml")
    camera = OrthoTopCamera(scenario.arena.width_m, scenario.arena.height_m, width, height)
    return scenario, camera, render_topview(scenario, camera)


@pytest.fixture(scope="module", params=sorted(READERS))
def case(request, one_thread):
    factory, expected = READERS[request.param]
    reader = factory()
    _, _, image = _scenario_view(SCENARIO, W, H)
    return reader, expected, reader.read(image)


def test_read_returns_a_scene_description_of_the_image(case):
    reader, _, scene = case
    assert type(scene) is SceneDescription
    assert isinstance(reader.name, str) and reader.name and scene.reader == reader.name
    assert scene.image_size == (W, H)
    assert isinstance(scene.free_text, str)
    assert scene.objects or scene.free_text.strip(), "a reader must say something about a non-empty scene"


def test_objects_lie_inside_the_image_with_a_confidence(case):
    _, _, scene = case
    for obj in scene.objects:
        assert -0.5 <= obj.u_px <= W - 0.5 and -0.5 <= obj.v_px <= H - 0.5, obj
        assert 0.0 <= obj.confidence <= 1.0
        assert obj.x_m is None and obj.y_m is None  # no camera given: no metric positions invented


def test_labels_and_phrases_are_non_empty_strings(case):
    _, _, scene = case
    for obj in scene.objects:
        assert isinstance(obj.class_text, str) and obj.class_text.strip()
        assert obj.class_name is None or (isinstance(obj.class_name, str) and obj.class_name.strip())
    for phrase in split_object_phrases(scene.free_text):
        assert isinstance(phrase.text, str) and phrase.text.strip()


def test_objects_are_the_ones_seen_or_recorded(case):
    _, expected, scene = case
    if expected is None:  # malformed recording: whatever parses must still pass the checks above
        assert all(obj.class_text for obj in scene.objects)
    else:
        assert sorted(scene.class_texts) == sorted(expected)


def test_pixel_positions_follow_the_image_size(case):
    """The same scene read at twice the size gives positions twice as far from the image's corner."""
    reader, _, scene = case
    _, _, big = _scenario_view(SCENARIO, 2 * W, 2 * H)
    bigger = reader.read(big)
    assert bigger.image_size == (2 * W, 2 * H)
    assert sorted(bigger.class_texts) == sorted(scene.class_texts)
    small = sorted((o.class_text, o.u_px, o.v_px) for o in scene.objects)
    large = sorted((o.class_text, (o.u_px + 0.5) / 2 - 0.5, (o.v_px + 0.5) / 2 - 0.5) for o in bigger.objects)
    for (_, u0, v0), (_, u1, v1) in zip(small, large, strict=True):
        assert abs(u0 - u1) <= 1.0 and abs(v0 - v1) <= 1.0  # a detector may move a peak by a pixel


BAD_IMAGES = {
    "int32": np.zeros((H, W, 3), np.int32),
    "two-channels": np.zeros((H, W, 2), np.uint8),
    "flat": np.zeros(W, np.uint8),
    "empty": np.zeros((0, W, 3), np.uint8),
    "nan": np.full((H, W, 3), np.nan),
    "list": [[[0, 0, 0]]],
}


@pytest.mark.parametrize("bad", sorted(BAD_IMAGES))
def test_bad_image_is_a_one_line_error(case, bad):
    reader, _, _ = case
    with pytest.raises(ImpedanceDiffusionError) as info:
        reader.read(BAD_IMAGES[bad])
    message = str(info.value)
    assert message.strip() and "\n" not in message


# --- readers that look at the image ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def embedded(one_thread) -> EmbeddedReader:
    return READERS["embedded"][0]()


@pytest.mark.parametrize("name", ["e1_a", "e4_a", "e6_a", "e7_a"])
def test_embedded_reader_finds_objects_near_the_true_obstacles(embedded, name):
    scenario, camera, image = _scenario_view(name, 128, 128)
    scene = embedded.read(image)
    assert len(scene.objects) == len(scenario.obstacles)
    found = np.array([o.position_px for o in scene.objects])
    for obstacle in scenario.obstacles:
        true_px = camera.metres_to_pixels(np.array([obstacle.position_at(0.0)]))[0]
        distance_px = np.hypot(*(found - true_px).T)
        nearest = int(np.argmin(distance_px))
        assert distance_px[nearest] < 3.0, (obstacle.name, distance_px[nearest])  # 3 px = 0.08 m here
        assert scene.objects[nearest].class_text == obstacle.kind
