"""Association: match perceived objects to the tracked obstacles, so every obstacle gets its class's parameters.

Detections (with metric positions) are matched one-to-one to obstacles by nearest distance (Hungarian
assignment, gated by ``max_distance_m``). Each matched obstacle takes the retrieved class of its detection;
obstacles that no detection explains get the conservative ("unknown") parameter set.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from impedance_diffusion.errors import InputError
from impedance_diffusion.perception.base import DetectedObject
from impedance_diffusion.retrieval.parameters import UNKNOWN_CLASS, ImpedanceParameters, ParameterTable
from impedance_diffusion.retrieval.retriever import PhraseResolution
from impedance_diffusion.world.scenario import Obstacle


@dataclass(frozen=True)
class ObstacleAssignment:
    """The perceived class and parameters of one tracked obstacle.

    Attributes:
        obstacle_name: the tracked obstacle.
        class_name: the class retrieved for its detection, or ``"unknown"``.
        params: that class's parameters (the conservative set for ``"unknown"``).
        detection_index: index of the matched detection, None when unmatched.
        distance_m: distance between detection and obstacle centre, None when unmatched.
    """

    obstacle_name: str
    class_name: str
    params: ImpedanceParameters
    detection_index: int | None
    distance_m: float | None


def obstacle_centre_m(obstacle: Obstacle, t_s: float = 0.0) -> tuple[float, float]:
    """The point a detector reports for an obstacle: its centre (a gate's: the midpoint of its posts)."""
    return obstacle.position_at(t_s)


def associate(
    detections: Sequence[DetectedObject],
    resolutions: Sequence[PhraseResolution],
    obstacles: Sequence[Obstacle],
    table: ParameterTable,
    max_distance_m: float = 0.5,
    t_s: float = 0.0,
) -> list[ObstacleAssignment]:
    """One assignment per obstacle (same order as ``obstacles``).

    Args:
        detections: perceived objects with metric positions (``x_m``, ``y_m`` set).
        resolutions: the retrieval decision of each detection (same order as ``detections``).
        obstacles: the tracked obstacles (e.g. from motion capture or the scenario).
        table: parameter table for the conservative fallback.
        max_distance_m: detections farther than this from an obstacle are not matched to it.
        t_s: time at which moving obstacles are taken.
    """
    if len(detections) != len(resolutions):
        raise InputError(f"got {len(detections)} detections but {len(resolutions)} retrieval results")
    usable = [
        i
        for i, (d, r) in enumerate(zip(detections, resolutions, strict=True))
        if d.x_m is not None and d.y_m is not None and not r.ignored
    ]
    matched: dict[int, tuple[int, float]] = {}
    if usable and obstacles:
        det_xy = np.array([[detections[i].x_m, detections[i].y_m] for i in usable], dtype=float)
        obs_xy = np.array([obstacle_centre_m(o, t_s) for o in obstacles], dtype=float)
        dist = np.linalg.norm(obs_xy[:, None, :] - det_xy[None, :, :], axis=2)
        cost = np.where(dist <= max_distance_m, dist, 1e6)
        rows, cols = linear_sum_assignment(cost)
        for r, c in zip(rows, cols, strict=True):
            if dist[r, c] <= max_distance_m:
                matched[int(r)] = (usable[int(c)], float(dist[r, c]))
    out = []
    for k, obstacle in enumerate(obstacles):
        if k in matched:
            index, distance = matched[k]
            res = resolutions[index]
            out.append(ObstacleAssignment(obstacle.name, res.class_name, res.params, index, distance))
        else:
            out.append(ObstacleAssignment(obstacle.name, UNKNOWN_CLASS, table.conservative, None, None))
    return out


class PerceivedParameters:
    """A parameter source built from perception: per-obstacle parameters, class lookups from the table.

    The swarm controller asks :meth:`for_obstacle` for each tracked obstacle; obstacles not in the
    assignment (e.g. appeared later) get the conservative set. Implements
    ``control.parameter_source.ParameterSource``.
    """

    def __init__(self, assignments: Sequence[ObstacleAssignment], table: ParameterTable) -> None:
        self._by_name = {a.obstacle_name: a for a in assignments}
        self.table = table

    def for_obstacle(self, obstacle_name: str, class_name: str = UNKNOWN_CLASS) -> ImpedanceParameters:
        """Parameters perceived for ``obstacle_name``; ``class_name`` (the scenario's class) is not used:
        perception decides, and an obstacle it never explained gets the conservative set."""
        assignment = self._by_name.get(obstacle_name)
        return assignment.params if assignment is not None else self.table.conservative

    def class_of(self, name: str) -> str:
        assignment = self._by_name.get(name)
        return assignment.class_name if assignment is not None else UNKNOWN_CLASS

    def for_class(self, name: str) -> ImpedanceParameters:
        """The table's parameters of class ``name`` (the conservative set if unknown)."""
        return self.table.for_class(name)

    @property
    def assignments(self) -> tuple[ObstacleAssignment, ...]:
        return tuple(self._by_name.values())
