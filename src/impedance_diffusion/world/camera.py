"""Cameras that map floor points (metres) to image pixels and back: see :mod:`impedance_diffusion.world.cameras`.

This module keeps the short import path ``impedance_diffusion.world.camera`` for the package's cameras.
"""

from impedance_diffusion.world.cameras import (
    CalibratedCamera,
    Camera,
    HomographyCamera,
    OrthoTopCamera,
    PinholeCeilingCamera,
    local_metres_per_pixel,
    pixel_grid,
)

__all__ = [
    "CalibratedCamera",
    "Camera",
    "HomographyCamera",
    "OrthoTopCamera",
    "PinholeCeilingCamera",
    "local_metres_per_pixel",
    "pixel_grid",
]
