"""The semantic layer end to end: image -> scene reader -> retrieval -> association -> parameters.

This is the paper's VLM-RAG step: the reader says what is in the image, Sentence-BERT + FAISS retrieval maps
each description to an impedance parameter set, and association gives every tracked obstacle its set.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from impedance_diffusion.perception.base import DetectedObject, SceneDescription, SceneReader
from impedance_diffusion.retrieval.retriever import PhraseResolution, Retriever
from impedance_diffusion.semantics.association import ObstacleAssignment, PerceivedParameters, associate
from impedance_diffusion.world.scenario import Obstacle


@dataclass(frozen=True)
class Perception:
    """What the semantic layer concluded about one image.

    Attributes:
        scene: the reader's output (objects with pixel and metre positions, free text).
        resolutions: retrieval decision per detected object (or per phrase of the free text when the reader
            placed no objects).
        assignments: per tracked obstacle, the class and parameters (empty when no obstacles were given).
        parameters: the parameter source the swarm controller reads.
    """

    scene: SceneDescription
    resolutions: tuple[PhraseResolution, ...]
    assignments: tuple[ObstacleAssignment, ...]
    parameters: PerceivedParameters

    def to_dict(self) -> dict:
        """JSON form: ``objects`` (class, x_m, y_m, confidence) and ``parameters`` per class."""
        objects = []
        for obj, res in zip(self.scene.objects, self.resolutions, strict=False):
            objects.append(
                {
                    "class": res.class_name,
                    "text": obj.class_text,
                    "x_m": obj.x_m,
                    "y_m": obj.y_m,
                    "u_px": obj.u_px,
                    "v_px": obj.v_px,
                    "confidence": obj.confidence,
                    "score": res.score,
                    "ignored": res.ignored,
                }
            )
        classes = sorted(
            {r.class_name for r in self.resolutions if not r.ignored}
            | {a.class_name for a in self.assignments}
        )
        parameters = {}
        for name in classes:
            params = self.parameters.for_class(name)
            match = next((r for r in self.resolutions if r.class_name == name), None)
            parameters[name] = {
                "entry": name,
                "matched_text": match.matched_text if match else "",
                "score": match.score if match else None,
                "values": params.to_dict(),
            }
        out = {
            "reader": self.scene.reader,
            "free_text": self.scene.free_text,
            "objects": objects,
            "parameters": parameters,
        }
        if self.assignments:
            out["obstacles"] = [
                {"name": a.obstacle_name, "class": a.class_name, "distance_m": a.distance_m}
                for a in self.assignments
            ]
        return out


def resolve_objects(retriever: Retriever, objects: Sequence[DetectedObject]) -> list[PhraseResolution]:
    """Retrieval decision per detected object: a known ``class_name`` is used as is, else ``class_text``.

    Returns one resolution per object, in order; check ``ignored`` to drop non-obstacles (e.g. a VLM pointing
    at a drone).
    """
    return retriever.resolve_labelled([o.class_text for o in objects], [o.class_name for o in objects])


def perceive(
    image: np.ndarray,
    reader: SceneReader,
    retriever: Retriever,
    pixels_to_metres: Callable[[np.ndarray], np.ndarray] | None = None,
    obstacles: Sequence[Obstacle] = (),
    max_distance_m: float = 0.5,
) -> Perception:
    """Run the reader on ``image`` (H, W, 3) uint8, retrieve parameters and associate them to ``obstacles``."""
    scene = reader.read(image)
    if pixels_to_metres is not None:
        scene = scene.with_metric_positions(pixels_to_metres)
    if scene.objects:
        resolutions = tuple(resolve_objects(retriever, scene.objects))
    else:
        resolutions = tuple(retriever.resolve_scene(scene.free_text).objects)
    assignments: tuple[ObstacleAssignment, ...] = ()
    if obstacles:
        if scene.objects:
            assignments = tuple(
                associate(scene.objects, resolutions, obstacles, retriever.table, max_distance_m)
            )
        else:
            assignments = tuple(associate([], [], obstacles, retriever.table, max_distance_m))
    return Perception(scene, resolutions, assignments, PerceivedParameters(assignments, retriever.table))
