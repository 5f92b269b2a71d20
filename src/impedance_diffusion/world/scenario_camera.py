"""The orthographic top-view camera of a scenario's arena: the one place that builds it."""

from __future__ import annotations

from impedance_diffusion.world.cameras import OrthoTopCamera
from impedance_diffusion.world.scenario import Scenario


def scenario_camera(scenario: Scenario, size_px: int) -> OrthoTopCamera:
    """The orthographic top-view camera of a scenario's arena, ``size_px`` pixels on each side."""
    return OrthoTopCamera(scenario.arena.width_m, scenario.arena.height_m, size_px, size_px)
