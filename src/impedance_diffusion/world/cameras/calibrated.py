"""A calibrated camera: OpenCV-style intrinsics and distortion, and its pose in the arena frame.

The model is OpenCV's (``cv2.projectPoints`` with five distortion coefficients): a floor point ``X`` (arena
frame, metres, ``z`` up) goes to the camera frame as ``X_c = R^T (X - C)`` (``R``: camera-to-arena rotation,
``C``: camera position), to normalised coordinates ``(x, y) = (X_c / Z_c, Y_c / Z_c)``, is distorted with
``k1, k2, k3`` (radial) and ``p1, p2`` (tangential) and lands on pixel ``(fx x_d + cx, fy y_d + cy)``. The
camera frame is OpenCV's: ``x`` along image columns, ``y`` along rows (down), ``z`` along the optical axis.
A pixel is mapped back by undistorting iteratively and intersecting its ray with the plane ``z = plane_z_m``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from impedance_diffusion.errors import ConfigError, short_repr
from impedance_diffusion.world.cameras.base import as_points, check_image_size, check_positive_finite

#: Fixed-point iterations of the undistortion at most, and the normalised-coordinate change that ends them.
UNDISTORT_MAX_ITERATIONS = 200
UNDISTORT_TOLERANCE = 1e-14


def look_down_rotation(yaw_deg: float = 0.0) -> np.ndarray:
    """Camera-to-arena rotation (3x3) of a camera looking straight down, image right = +x, image up = +y at yaw 0."""
    a = math.radians(yaw_deg)
    c, s = math.cos(a), math.sin(a)
    # camera x (columns) -> arena (c, s, 0); camera y (rows, down) -> arena (s, -c, 0); camera z -> arena -z
    return np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])


@dataclass(frozen=True)
class CalibratedCamera:
    """A calibrated lab camera: intrinsics, five distortion coefficients and the camera's pose in the arena.

    Attributes:
        fx, fy: focal lengths, pixels.
        cx, cy: principal point, pixels (integer values at pixel centres, as OpenCV).
        width_px, height_px: image size.
        rotation: 3x3 camera-to-arena rotation (its columns are the camera's x, y, z axes in the arena frame).
        position_m: camera centre in the arena frame, metres (``z`` above the floor).
        k1, k2, k3: radial distortion; p1, p2: tangential distortion (OpenCV's order k1, k2, p1, p2, k3).
        plane_z_m: height of the plane that pixels map to (0 = floor).
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width_px: int
    height_px: int
    rotation: tuple[tuple[float, float, float], ...]
    position_m: tuple[float, float, float]
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0
    plane_z_m: float = 0.0

    def __post_init__(self) -> None:
        src = "CalibratedCamera"
        for name in ("fx", "fy"):
            object.__setattr__(self, name, check_positive_finite(src, name, getattr(self, name)))
        for name in ("cx", "cy", "k1", "k2", "p1", "p2", "k3", "plane_z_m"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ConfigError(f"{src}: field '{name}' = {short_repr(value)}: must be a finite number")
            object.__setattr__(self, name, float(value))
        check_image_size(src, self.width_px, self.height_px)
        try:
            r = np.asarray(self.rotation, dtype=float)
            c = np.asarray(self.position_m, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(
                f"{src}: fields 'rotation'/'position_m': must be a 3x3 matrix and 3 numbers"
            ) from None
        if r.shape != (3, 3) or not np.isfinite(r).all():
            raise ConfigError(
                f"{src}: field 'rotation' = {short_repr(self.rotation)}: must be a finite 3x3 matrix"
            )
        if not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
            raise ConfigError(
                f"{src}: field 'rotation' = {short_repr(self.rotation)}: is not a rotation matrix"
            )
        if c.shape != (3,) or not np.isfinite(c).all():
            raise ConfigError(
                f"{src}: field 'position_m' = {short_repr(self.position_m)}: must be 3 finite numbers"
            )
        if not c[2] > self.plane_z_m:
            raise ConfigError(
                f"{src}: field 'position_m' = {short_repr(self.position_m)}: must be above the plane"
            )
        if not r[2, 2] < 0:
            raise ConfigError(
                f"{src}: field 'rotation': the optical axis points {'up' if r[2, 2] > 0 else 'sideways'}; a ceiling "
                "camera looks down at the floor"
            )
        object.__setattr__(self, "rotation", tuple(tuple(float(v) for v in row) for row in r))
        object.__setattr__(self, "position_m", tuple(float(v) for v in c))

    @classmethod
    def from_opencv_extrinsics(cls, rvec: np.ndarray, tvec: np.ndarray, **intrinsics) -> CalibratedCamera:
        """Build from OpenCV's arena-to-camera extrinsics (``solvePnP``'s ``rvec``, ``tvec``).

        Args:
            rvec: (3,) Rodrigues rotation vector, arena -> camera.
            tvec: (3,) translation, arena -> camera, metres.
            **intrinsics: ``fx, fy, cx, cy, width_px, height_px`` and the optional distortion coefficients.
        """
        from scipy.spatial.transform import Rotation

        r_cw = Rotation.from_rotvec(np.asarray(rvec, dtype=float).reshape(3)).as_matrix()
        t = np.asarray(tvec, dtype=float).reshape(3)
        r_wc = r_cw.T
        return cls(rotation=tuple(map(tuple, r_wc)), position_m=tuple(-r_wc @ t), **intrinsics)

    def _r(self) -> np.ndarray:
        return np.asarray(self.rotation, dtype=float)

    def _distort(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r2 = x * x + y * y
        radial = 1 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
        xd = x * radial + 2 * self.p1 * x * y + self.p2 * (r2 + 2 * x * x)
        yd = y * radial + self.p1 * (r2 + 2 * y * y) + 2 * self.p2 * x * y
        return xd, yd

    def _undistort(self, xd: np.ndarray, yd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Invert the distortion by fixed-point iteration (as OpenCV's ``undistortPoints``), then Newton steps."""
        x, y = xd.copy(), yd.copy()
        for _ in range(UNDISTORT_MAX_ITERATIONS):
            r2 = x * x + y * y
            radial = 1 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
            dx = 2 * self.p1 * x * y + self.p2 * (r2 + 2 * x * x)
            dy = self.p1 * (r2 + 2 * y * y) + 2 * self.p2 * x * y
            with np.errstate(divide="ignore", invalid="ignore"):
                nx, ny = (xd - dx) / radial, (yd - dy) / radial
            change = np.nanmax(np.abs(np.concatenate([nx - x, ny - y]))) if nx.size else 0.0
            x, y = nx, ny
            if not change > UNDISTORT_TOLERANCE:
                break
        ok = np.isfinite(x) & np.isfinite(y)
        fx, fy = self._distort(x, y)
        ok &= np.hypot(fx - xd, fy - yd) < 1e-9  # a pixel outside the lens model's invertible range
        return np.where(ok, x, np.nan), np.where(ok, y, np.nan)

    def metres_to_pixels(self, points_m: np.ndarray) -> np.ndarray:
        p = as_points(points_m)
        world = np.column_stack([p, np.full(len(p), self.plane_z_m)])
        cam = (world - np.asarray(self.position_m)) @ self._r()  # R^T (X - C), row-wise
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.where(cam[:, 2] > 0, cam[:, 0] / cam[:, 2], np.nan)
            y = np.where(cam[:, 2] > 0, cam[:, 1] / cam[:, 2], np.nan)
        xd, yd = self._distort(x, y)
        return np.stack([self.fx * xd + self.cx, self.fy * yd + self.cy], axis=1)

    def pixels_to_metres(self, points_px: np.ndarray) -> np.ndarray:
        p = as_points(points_px)
        x, y = self._undistort((p[:, 0] - self.cx) / self.fx, (p[:, 1] - self.cy) / self.fy)
        rays = np.column_stack([x, y, np.ones_like(x)]) @ self._r().T  # R d, row-wise
        c = np.asarray(self.position_m)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (self.plane_z_m - c[2]) / rays[:, 2]
        s = np.where(s > 0, s, np.nan)  # rays that never reach the plane
        return c[:2] + rays[:, :2] * s[:, None]
