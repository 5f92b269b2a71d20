"""The planner seam: every global planner turns an image (or a scenario) plus start and goal into a Plan.

Pixel convention used across the package: a pixel coordinate is ``(u, v)`` = (column, row) as floats, with
integer values at pixel centres; ``v`` grows downwards. Metric coordinates are ``(x, y)`` on the floor, ``y``
up, in metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class Plan:
    """A global path from start to goal.

    Attributes:
        path_px: (N, 2) float waypoints in pixels ``(u, v)``; first is the start, last the goal.
        path_m: (N, 2) float waypoints in metres ``(x, y)`` on the floor, or None when no camera was given.
        planner: name of the planner that produced it (``astar``, ``diffusion`` ...).
        inference_ms: wall time spent planning, milliseconds.
        confidence: in [0, 1]; 1 for exact planners, the learned planner's own score otherwise.
        probability: optional (H, W) float map in [0, 1] the path was extracted from (learned planners).
        info: extra planner-specific values (``num_steps``, ``num_candidates`` ...), JSON-serialisable.
        valid: False when the planner could not stand behind the path (a learned planner that found no way, or
            a path crossing the occupancy estimate it was given); such a plan must not be flown.
        failure_reason: one line saying why the plan is invalid; None when valid.
    """

    path_px: np.ndarray
    path_m: np.ndarray | None
    planner: str
    inference_ms: float
    confidence: float = 1.0
    probability: np.ndarray | None = None
    info: dict[str, Any] = field(default_factory=dict)
    valid: bool = True
    failure_reason: str | None = None


@runtime_checkable
class Planner(Protocol):
    """Anything that plans a path on a top-view image.

    A planner that plans on scenarios (:func:`~impedance_diffusion.planning.scenario_planning.plan_on_scenario`)
    also states ``image_size_px``: the side of the square top view it wants, in pixels.
    """

    name: str

    def plan(self, image: np.ndarray, start_px: tuple[float, float], goal_px: tuple[float, float]) -> Plan:
        """Plan on an RGB uint8 image of shape (H, W, 3) from ``start_px`` to ``goal_px`` (``(u, v)`` pixels)."""
        ...
