"""Where FPV images come from: the :class:`ViewSource` seam, and the simulator's implementation.

A view source answers "what does the camera see from this pose": the scenario renderer here, a live camera
stream on a real drone (the drone flies to the pose, then its frame and a floor segmentation are returned).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from impedance_diffusion.world.fpv_camera import FPVCamera
from impedance_diffusion.world.fpv_render import FPVRender, FPVRenderConfig, FPVScene, render_fpv
from impedance_diffusion.world.scenario import Scenario


@runtime_checkable
class ViewSource(Protocol):
    """Anything that returns the FPV view from a camera pose."""

    def view(self, camera: FPVCamera) -> FPVRender:
        """The view of ``camera`` (pose and intrinsics): image (H, W, 3) uint8 and floor mask (H, W) bool.

        ``depth_m`` (H, W) is used to check that a projected goal is not occluded; a source without depth may
        fill it with the floor distance of each floor pixel.
        """
        ...


class ScenarioViewSource:
    """Renders a scenario's FPV views (fixed colours, no augmentation: what the simulator's camera sees).

    Args:
        scenario: the scene.
        t_s: time at which moving obstacles are placed.
        config: renderer settings.
    """

    def __init__(self, scenario: Scenario, t_s: float = 0.0, config: FPVRenderConfig | None = None) -> None:
        self.scenario = scenario
        self.config = config if config is not None else FPVRenderConfig()
        self.t_s = float(t_s)
        self._scene = FPVScene(scenario, t_s=self.t_s, config=self.config)

    def view(self, camera: FPVCamera) -> FPVRender:
        """Ray-cast the scenario into ``camera``."""
        return render_fpv(self.scenario, camera, t_s=self.t_s, config=self.config, scene=self._scene)
