"""Cameras looking straight down: the orthographic top view and the pinhole ceiling camera."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from impedance_diffusion.errors import ConfigError, short_repr
from impedance_diffusion.world.cameras.base import (
    MIN_FOV_DEG,
    as_points,
    check_image_size,
    check_positive_finite,
)


def _check_point(source: str, name: str, value: object) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in value)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise ConfigError(
            f"{source}: field '{name}' = {short_repr(value)}: must be two numbers (x, y)"
        ) from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ConfigError(f"{source}: field '{name}' = {short_repr(value)}: must be finite")
    return x, y


@dataclass(frozen=True)
class OrthoTopCamera:
    """Orthographic top view: the floor rectangle ``origin + [0, W] x [0, H]`` metres fills the image exactly.

    Attributes:
        arena_width_m, arena_height_m: floor extent the image covers, metres.
        width_px, height_px: image size.
        origin_m: floor point at the image's bottom-left corner, metres (``(0, 0)``: the arena's corner).
    """

    arena_width_m: float
    arena_height_m: float
    width_px: int = 64
    height_px: int = 64
    origin_m: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("arena_width_m", "arena_height_m", "width_px", "height_px"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ConfigError(
                    f"OrthoTopCamera: field '{name}' = {short_repr(value)}: must be a positive number"
                )
        object.__setattr__(self, "origin_m", _check_point("OrthoTopCamera", "origin_m", self.origin_m))

    @property
    def metres_per_pixel(self) -> tuple[float, float]:
        return self.arena_width_m / self.width_px, self.arena_height_m / self.height_px

    def metres_to_pixels(self, points_m: np.ndarray) -> np.ndarray:
        p = as_points(points_m)
        sx, sy = self.metres_per_pixel
        x0, y0 = self.origin_m
        top = y0 + self.arena_height_m
        return np.stack([(p[:, 0] - x0) / sx - 0.5, (top - p[:, 1]) / sy - 0.5], axis=1)

    def pixels_to_metres(self, points_px: np.ndarray) -> np.ndarray:
        p = as_points(points_px)
        sx, sy = self.metres_per_pixel
        x0, y0 = self.origin_m
        top = y0 + self.arena_height_m
        return np.stack([x0 + (p[:, 0] + 0.5) * sx, top - (p[:, 1] + 0.5) * sy], axis=1)


@dataclass(frozen=True)
class PinholeCeilingCamera:
    """A ceiling camera looking straight down, as in the authors' lab (4.4 m, 78 deg diagonal, 1920x1080).

    No lens distortion; for a tilted or distorting lens use
    :class:`~impedance_diffusion.world.cameras.calibrated.CalibratedCamera`.

    Attributes:
        height_m: camera height above the floor.
        diagonal_fov_deg: diagonal field of view.
        width_px, height_px: image size.
        centre_m: floor point below the camera (the principal point's ground position), usually the arena
            centre.
        plane_z_m: height of the plane that pixels map to (0 = floor; 1.0 = the flight altitude).
        yaw_deg: rotation of the image about the vertical: 0 = image right is +x, image up is +y; positive
            turns the camera counter-clockwise seen from above.
    """

    height_m: float = 4.4
    diagonal_fov_deg: float = 78.0
    width_px: int = 1920
    height_px: int = 1080
    centre_m: tuple[float, float] = (1.75, 1.75)
    plane_z_m: float = 0.0
    yaw_deg: float = 0.0

    def __post_init__(self) -> None:
        src = "PinholeCeilingCamera"
        check_positive_finite(src, "height_m", self.height_m)
        fov = self.diagonal_fov_deg
        if not (isinstance(fov, int | float) and MIN_FOV_DEG <= fov < 180):
            raise ConfigError(
                f"{src}: field 'diagonal_fov_deg' = {short_repr(fov)}: must be in [{MIN_FOV_DEG:g}, 180)"
            )
        if not (isinstance(self.plane_z_m, int | float) and 0 <= self.plane_z_m < self.height_m):
            raise ConfigError(
                f"{src}: field 'plane_z_m' = {short_repr(self.plane_z_m)}: must be in [0, height_m)"
            )
        if not (isinstance(self.yaw_deg, int | float) and math.isfinite(self.yaw_deg)):
            raise ConfigError(f"{src}: field 'yaw_deg' = {short_repr(self.yaw_deg)}: must be a finite number")
        check_image_size(src, self.width_px, self.height_px)
        object.__setattr__(self, "centre_m", _check_point(src, "centre_m", self.centre_m))

    @property
    def focal_px(self) -> float:
        """Focal length in pixels from the diagonal field of view."""
        half_diag_px = math.hypot(self.width_px, self.height_px) / 2
        return half_diag_px / math.tan(math.radians(self.diagonal_fov_deg) / 2)

    @property
    def principal_point_px(self) -> tuple[float, float]:
        return (self.width_px - 1) / 2, (self.height_px - 1) / 2

    def _depth_m(self) -> float:
        return self.height_m - self.plane_z_m

    def _yaw(self) -> tuple[float, float]:
        a = math.radians(self.yaw_deg)
        return math.cos(a), math.sin(a)

    def metres_to_pixels(self, points_m: np.ndarray) -> np.ndarray:
        p = as_points(points_m)
        f, (cu, cv), depth = self.focal_px, self.principal_point_px, self._depth_m()
        c, s = self._yaw()
        dx, dy = p[:, 0] - self.centre_m[0], p[:, 1] - self.centre_m[1]
        right, up = c * dx + s * dy, -s * dx + c * dy  # floor offset in the image's axes
        return np.stack([cu + f * right / depth, cv - f * up / depth], axis=1)

    def pixels_to_metres(self, points_px: np.ndarray) -> np.ndarray:
        p = as_points(points_px)
        f, (cu, cv), depth = self.focal_px, self.principal_point_px, self._depth_m()
        c, s = self._yaw()
        right, up = (p[:, 0] - cu) * depth / f, -(p[:, 1] - cv) * depth / f
        return np.stack(
            [self.centre_m[0] + c * right - s * up, self.centre_m[1] + s * right + c * up], axis=1
        )

    def floor_footprint_m(self) -> tuple[float, float]:
        """Width and height (metres) of the plane area the image covers (along the image's axes)."""
        f, depth = self.focal_px, self._depth_m()
        return self.width_px * depth / f, self.height_px * depth / f
