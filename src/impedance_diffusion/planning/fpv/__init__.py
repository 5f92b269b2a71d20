"""Diffusion Planner 2: the FPV diffusion planner with automatic multi-stage inference.

- :mod:`.config`: :class:`FPVPlannerConfig` and the default checkpoint folder;
- :mod:`.views`: the :class:`ViewSource` seam (simulator renders, live cameras);
- :mod:`.waypoint`: what a view tells the planner (free floor, occupancy) and the waypoint rule;
- :mod:`.floor_map`: the top-down map of the views so far and its cost-to-go (the waypoint rule's default);
- :mod:`.stitch`: back-projecting legs and joining them in the world frame;
- :mod:`.planner`: :class:`TwoStageFPVPlanner`;
- :mod:`.cross_modal`: the paper's cross-modal mode on a top-view image (:class:`CrossModalFPVPlanner`).
"""

from impedance_diffusion.planning.fpv.config import (
    FPVPlannerConfig,
    default_fpv_checkpoint,
    fpv_leg_sampler,
    require_fpv_checkpoint,
)
from impedance_diffusion.planning.fpv.cross_modal import DISTRIBUTION_SHIFT_NOTE, CrossModalFPVPlanner
from impedance_diffusion.planning.fpv.planner import TwoStageFPVPlanner
from impedance_diffusion.planning.fpv.views import ScenarioViewSource, ViewSource

__all__ = [
    "DISTRIBUTION_SHIFT_NOTE",
    "CrossModalFPVPlanner",
    "FPVPlannerConfig",
    "ScenarioViewSource",
    "TwoStageFPVPlanner",
    "ViewSource",
    "default_fpv_checkpoint",
    "fpv_leg_sampler",
    "require_fpv_checkpoint",
]
