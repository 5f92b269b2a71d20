"""The paper's cross-modal mode: the FPV checkpoint planning on a *top-view* image through a given midpoint.

The paper deploys Diffusion Planner 2 on top-view inputs with two inferences (start -> intermediate point ->
goal). The FPV model never saw a top view in training, so these plans are out of its training distribution;
every plan says so in ``info["distribution_shift"]`` and is named ``fpv-cross-modal``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from impedance_diffusion.errors import InputError, short_repr
from impedance_diffusion.planning.base import Plan
from impedance_diffusion.planning.diffusion.planner import DiffusionPlanner
from impedance_diffusion.planning.fpv.legs import LegPlannerSettings
from impedance_diffusion.world.polyline import chaikin_smooth, cumulative_length

DISTRIBUTION_SHIFT_NOTE = (
    "cross-modal: an FPV-trained checkpoint planning on a top-view image (out of its training distribution)"
)


class CrossModalFPVPlanner(LegPlannerSettings):
    """Two FPV-model inferences on one top-view image, start -> ``via_px`` -> goal, joined at the midpoint.

    Args:
        leg_planner: the diffusion planner loaded from an FPV checkpoint.
        via_px: ``(u, v)`` midpoint in the pixels of the image given to :meth:`plan`.
        joint_smooth_px: the joint is smoothed over this many pixels of arc length on either side.
    """

    name = "fpv-cross-modal"
    accepts_occupancy = True

    def __init__(
        self, leg_planner: DiffusionPlanner, via_px: tuple[float, float], joint_smooth_px: float = 2.0
    ) -> None:
        via = np.asarray(via_px, dtype=float).reshape(-1)
        if via.shape != (2,) or not np.all(np.isfinite(via)):
            raise InputError(f"--via must be a finite (u, v) pixel, got {short_repr(via_px)}")
        self.leg_planner = leg_planner
        self.via_px = (float(via[0]), float(via[1]))
        self.joint_smooth_px = float(joint_smooth_px)

    @property
    def image_size_px(self) -> int:
        """Side of the square top view it plans on (the FPV model's input size)."""
        return self.leg_planner.image_size_px

    def plan(
        self,
        image: np.ndarray,
        start_px: tuple[float, float],
        goal_px: tuple[float, float],
        *,
        occupancy: np.ndarray | None = None,
        route_occupancy: np.ndarray | None = None,
    ) -> Plan:
        """Plan start -> via -> goal on the top-view ``image`` (H, W, 3); ``path_px`` in its pixels (the
        occupancy estimates as in :meth:`DiffusionPlanner.plan_batch`).

        Raises:
            InputError: the midpoint is outside the image or on the start or the goal.
        """
        first, second = self.leg_planner.plan_batch(
            [image, image],
            [start_px, self.via_px],
            [self.via_px, goal_px],
            [occupancy, occupancy],
            [route_occupancy, route_occupancy],
        )
        a, b = np.asarray(first.path_px, dtype=float), np.asarray(second.path_px, dtype=float)
        path = np.vstack([a, b[1:]])
        j = len(a) - 1
        if self.joint_smooth_px > 0 and 0 < j < len(path) - 1:
            s = cumulative_length(path)
            lo = max(0, min(j - 1, int(np.searchsorted(s, s[j] - self.joint_smooth_px))))
            hi = min(
                len(path) - 1, max(j + 1, int(np.searchsorted(s, s[j] + self.joint_smooth_px, "right")) - 1)
            )
            path = np.vstack([path[:lo], chaikin_smooth(path[lo : hi + 1], 3), path[hi + 1 :]])
        path[0], path[-1] = start_px, goal_px
        legs = (first, second)
        failures = [f"leg {i + 1}: {p.failure_reason}" for i, p in enumerate(legs) if not p.valid]
        info = {
            "distribution_shift": DISTRIBUTION_SHIFT_NOTE,
            "cross_modal": True,
            "via_px": list(self.via_px),
            "num_stages": 2,
            "stage_ms": [round(p.inference_ms, 2) for p in legs],
            "stages": [
                {
                    "stage": i + 1,
                    "valid": p.valid,
                    "failure_reason": p.failure_reason,
                    "planner": p.planner,
                    "fallback": p.info.get("fallback"),
                    "min_probability": p.info.get("min_probability"),
                    "num_candidates_tried": p.info.get("num_candidates_tried"),
                }
                for i, p in enumerate(legs)
            ],
            "min_probability": min(
                (p.info["min_probability"] for p in legs if p.info.get("min_probability") is not None),
                default=None,
            ),
            "num_candidates_tried": sum(p.info.get("num_candidates_tried") or 0 for p in legs),
            "fallback": "astar" if any(p.info.get("fallback") for p in legs) else None,
        }
        return replace(
            first,
            path_px=path,
            path_m=None,
            planner=self.name,
            inference_ms=first.inference_ms + second.inference_ms,
            confidence=min(first.confidence, second.confidence),
            probability=None,
            info=info,
            valid=not failures,
            failure_reason="; ".join(failures) or None,
        )
