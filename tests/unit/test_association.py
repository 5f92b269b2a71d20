"""Association of detections to tracked obstacles and the per-obstacle parameter source."""

from __future__ import annotations

import pytest

from impedance_diffusion.errors import InputError
from impedance_diffusion.perception.base import DetectedObject
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.retrieval.retriever import PhraseResolution
from impedance_diffusion.semantics.association import PerceivedParameters, associate
from impedance_diffusion.world.scenario import Obstacle

TABLE = default_parameter_table()


def _det(x: float, y: float, name: str) -> DetectedObject:
    return DetectedObject(class_text=name, u_px=0.0, v_px=0.0, x_m=x, y_m=y, confidence=0.9)


def _res(name: str, ignored: bool = False) -> PhraseResolution:
    return PhraseResolution(name, name, 1.0, name, TABLE.for_class(name), ignored=ignored)


OBSTACLES = (
    Obstacle("pole", "cylinder", 1.0, 1.0, radius_m=0.1),
    Obstacle("person", "human", 2.0, 1.0, radius_m=0.25),
    Obstacle("seat", "chair", 1.5, 2.5, length_m=0.45, width_m=0.45),
)


def test_nearest_one_to_one_and_unmatched_gets_conservative():
    detections = [_det(2.05, 0.98, "human"), _det(0.97, 1.02, "cylinder")]
    out = associate(detections, [_res("human"), _res("cylinder")], OBSTACLES, TABLE)
    assert [a.class_name for a in out] == ["cylinder", "human", "unknown"]
    assert out[0].detection_index == 1 and out[0].distance_m == pytest.approx(0.0361, abs=1e-3)
    assert out[2].params == TABLE.conservative and out[2].detection_index is None


def test_assignment_is_global_not_greedy():
    # greedy nearest would give the middle detection to "a" and leave "b" far away
    obstacles = (
        Obstacle("a", "cylinder", 1.0, 1.0, radius_m=0.1),
        Obstacle("b", "cylinder", 1.4, 1.0, radius_m=0.1),
    )
    detections = [_det(1.2, 1.0, "cylinder"), _det(0.85, 1.0, "chair")]
    out = associate(detections, [_res("cylinder"), _res("chair")], obstacles, TABLE, max_distance_m=0.3)
    assert [a.detection_index for a in out] == [1, 0]
    assert [a.class_name for a in out] == ["chair", "cylinder"]


def test_gate_distance_and_ignored_detections():
    far = [_det(3.0, 3.0, "cylinder")]
    assert associate(far, [_res("cylinder")], OBSTACLES[:1], TABLE)[0].class_name == "unknown"
    ignored = [_det(1.0, 1.0, "cylinder")]
    assert (
        associate(ignored, [_res("cylinder", ignored=True)], OBSTACLES[:1], TABLE)[0].class_name == "unknown"
    )
    with pytest.raises(InputError):
        associate(far, [], OBSTACLES, TABLE)


def test_perceived_parameters_per_obstacle():
    out = associate([_det(1.0, 1.0, "human")], [_res("human")], OBSTACLES[:1], TABLE)
    source = PerceivedParameters(out, TABLE)
    # the pole was perceived as a person: it gets the human set, with its soft flag
    assert source.for_obstacle("pole") == TABLE.for_class("human")
    assert source.for_obstacle("pole").soft
    assert source.for_obstacle("never-seen") == TABLE.conservative
    assert source.for_class("gate") == TABLE.for_class("gate")
