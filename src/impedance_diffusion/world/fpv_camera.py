"""A first-person-view pinhole camera on the leader drone, and its pixel <-> floor-metre mapping.

The camera sits at ``position_m`` (x, y, z) in the world frame of :mod:`impedance_diffusion.world.scenario`
(z up from the floor), looks along the heading ``yaw_rad`` (counter-clockwise from +x) and is pitched down by
``pitch_down_deg``. Pixel coordinates follow the package convention: ``(u, v)`` = (column, row) floats, integer
values at pixel centres, ``v`` growing downwards; the principal point is the image centre.

A pixel's viewing ray is ``d = forward + (u - cu) / f * right - (v - cv) / f * up``. Rays that go down
(``d_z < 0``) meet the floor at ``X = C - (C_z / d_z) d``; the others (at or above the horizon) have no floor
point and map to NaN. The floor-to-image map is the homography :meth:`FPVCamera.floor_homography`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from impedance_diffusion.validation import (
    check_fields,
    check_finite,
    check_int,
    check_range,
    check_tuple,
    set_checked,
)
from impedance_diffusion.world.camera import pixel_grid


def _points(points: np.ndarray, columns: int) -> np.ndarray:
    return np.asarray(points, dtype=float).reshape(-1, columns)


@dataclass(frozen=True)
class FPVCamera:
    """A pinhole camera at the drone, pitched down, with a horizontal field of view ``hfov_deg``.

    Attributes:
        position_m: camera centre ``(x, y, z)`` in metres; ``z`` > 0 (above the floor).
        yaw_rad: heading of the optical axis, counter-clockwise from +x.
        pitch_down_deg: angle of the optical axis below the horizontal, in (-90, 90) degrees.
        hfov_deg: horizontal field of view in (0, 180) degrees (square pixels; the vertical one follows).
        width_px, height_px: image size.
    """

    position_m: tuple[float, float, float]
    yaw_rad: float = 0.0
    pitch_down_deg: float = 25.0
    hfov_deg: float = 90.0
    width_px: int = 64
    height_px: int = 64

    def __post_init__(self) -> None:
        source = type(self).__name__
        value = self.position_m.tolist() if isinstance(self.position_m, np.ndarray) else self.position_m
        position = check_tuple(check_finite, source, "position_m", value, length=3)
        set_checked(self, "position_m", position)
        check_range(source, "position_m[2]", position[2], 0.0, None, low_open=True)
        check_fields(self, check_finite, ("yaw_rad",))
        check_fields(self, check_range, ("pitch_down_deg",), -90.0, 90.0, low_open=True, high_open=True)
        check_fields(self, check_range, ("hfov_deg",), 0.0, 180.0, low_open=True, high_open=True)
        check_fields(self, check_int, ("width_px", "height_px"), 1, 16384)

    # --- intrinsics and orientation -------------------------------------------------------------------

    @property
    def focal_px(self) -> float:
        """Focal length in pixels: ``(W / 2) / tan(hfov / 2)``."""
        return (self.width_px / 2) / math.tan(math.radians(self.hfov_deg) / 2)

    @property
    def principal_point_px(self) -> tuple[float, float]:
        """Image centre ``(cu, cv)`` in pixels."""
        return (self.width_px - 1) / 2, (self.height_px - 1) / 2

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view in degrees."""
        return math.degrees(2 * math.atan((self.height_px / 2) / self.focal_px))

    def axes(self) -> np.ndarray:
        """(3, 3) rows ``forward, right, up``: the camera's unit axes in the world frame."""
        yaw, pitch = self.yaw_rad, math.radians(self.pitch_down_deg)
        cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
        forward = np.array([cy * cp, sy * cp, -sp])
        right = np.array([sy, -cy, 0.0])
        up = np.cross(right, forward)
        return np.stack([forward, right, up])

    def _ray_matrix(self) -> np.ndarray:
        """(3, 3) ``M`` with ``d = M @ (u, v, 1)`` the (unnormalised) ray of pixel ``(u, v)``."""
        forward, right, up = self.axes()
        f, (cu, cv) = self.focal_px, self.principal_point_px
        return np.stack([right / f, -up / f, forward - cu / f * right + cv / f * up], axis=1)

    # --- pixels -> rays -> floor ----------------------------------------------------------------------

    def pixel_rays(self, points_px: np.ndarray) -> np.ndarray:
        """(N, 2) pixels ``(u, v)`` -> (N, 3) unit ray directions in the world frame."""
        p = _points(points_px, 2)
        d = np.hstack([p, np.ones((len(p), 1))]) @ self._ray_matrix().T
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def image_rays(self) -> np.ndarray:
        """(H * W, 3) unit rays of every pixel centre, row-major."""
        return self.pixel_rays(pixel_grid(self.width_px, self.height_px))

    def pixels_to_metres(self, points_px: np.ndarray) -> np.ndarray:
        """(N, 2) pixels -> (N, 2) floor points ``X = C - (C_z / d_z) d`` in metres; NaN at or above the horizon."""
        d = self.pixel_rays(points_px)
        c = np.asarray(self.position_m)
        out = np.full((len(d), 2), np.nan)
        down = d[:, 2] < -1e-12
        t = -c[2] / d[down, 2]
        out[down] = c[:2] + t[:, None] * d[down, :2]
        return out

    def floor_mask_of_rays(self) -> np.ndarray:
        """(H, W) bool: the pixel's ray goes down to the floor (ignoring occlusion and walls)."""
        return (self.image_rays()[:, 2] < -1e-12).reshape(self.height_px, self.width_px)

    # --- floor -> pixels ------------------------------------------------------------------------------

    def world_to_pixels(self, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project (N, 3) world points.

        Returns:
            ``(pixels, depth_m)``: (N, 2) pixels ``(u, v)`` (NaN for points not in front of the camera) and
            (N,) depth along the optical axis in metres (<= 0 behind the camera).
        """
        p = _points(points_m, 3) - np.asarray(self.position_m)
        forward, right, up = self.axes()
        z, x, y = p @ forward, p @ right, p @ up
        f, (cu, cv) = self.focal_px, self.principal_point_px
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = np.stack([cu + f * x / z, cv - f * y / z], axis=1)
        uv[z <= 1e-9] = np.nan
        return uv, z

    def metres_to_pixels(self, points_m: np.ndarray) -> np.ndarray:
        """(N, 2) floor points (z = 0) in metres -> (N, 2) pixels; NaN for points not in front of the camera."""
        p = _points(points_m, 2)
        uv, _ = self.world_to_pixels(np.hstack([p, np.zeros((len(p), 1))]))
        return uv

    def in_image(self, points_px: np.ndarray) -> np.ndarray:
        """(N,) bool: the pixel position lies on the image (within half a pixel of a pixel centre)."""
        p = _points(points_px, 2)
        with np.errstate(invalid="ignore"):
            return (
                (p[:, 0] >= -0.5)
                & (p[:, 0] < self.width_px - 0.5)
                & (p[:, 1] >= -0.5)
                & (p[:, 1] < self.height_px - 0.5)
            )

    def floor_homography(self) -> np.ndarray:
        """(3, 3) homography pixels -> floor metres (homogeneous), valid for pixels below the horizon.

        Row-wise it is ``(C_x M_z - C_z M_x, C_y M_z - C_z M_y, M_z)`` where ``M`` is the pixel-to-ray matrix,
        i.e. the back-projection ``X = C - (C_z / d_z) d`` written projectively. Normalised to ``H[2, 2] = 1``
        when that entry is non-zero.
        """
        m = self._ray_matrix()
        cx, cy, cz = self.position_m
        h = np.stack([cx * m[2] - cz * m[0], cy * m[2] - cz * m[1], m[2]])
        return h / h[2, 2] if abs(h[2, 2]) > 1e-12 else h

    @property
    def floor_point_below_m(self) -> tuple[float, float]:
        """The floor point straight below the camera (the drone's own floor point)."""
        return float(self.position_m[0]), float(self.position_m[1])
