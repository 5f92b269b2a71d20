"""A fisheye camera: OpenCV's fisheye model (equidistant Kannala-Brandt, ``cv2.fisheye``) and a pose.

A floor point goes to the camera frame as for :class:`~impedance_diffusion.world.cameras.calibrated.
CalibratedCamera` (``X_c = R^T (X - C)``, OpenCV's axes); its angle off the optical axis
``theta = atan2(hypot(X_c, Y_c), Z_c)`` is distorted to ``theta_d = theta (1 + k1 theta^2 + k2 theta^4 +
k3 theta^6 + k4 theta^8)`` and the pixel is ``(fx theta_d cos(phi) + cx, fy theta_d sin(phi) + cy)``, ``phi``
the azimuth (``cv2.fisheye.projectPoints`` with zero skew). A pixel is mapped back by solving for ``theta``
with Newton steps (as ``cv2.fisheye.undistortPoints``) and intersecting the ray with ``z = plane_z_m``; rays at
or beyond 90 degrees off the axis never reach a floor below the camera and come back as NaN.
"""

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
from impedance_diffusion.world.cameras.calibrated import look_down_rotation

#: Newton iterations of the undistortion at most, and the angle change (rad) that ends them.
UNDISTORT_MAX_ITERATIONS = 50
UNDISTORT_TOLERANCE_RAD = 1e-12
#: Largest angle off the optical axis that maps to the floor, rad (just under 90 degrees).
MAX_FLOOR_ANGLE_RAD = math.radians(89.5)


@dataclass(frozen=True)
class FisheyeCamera:
    """A fisheye camera over the floor (OpenCV's fisheye model and the camera's pose in the arena).

    Attributes:
        fx, fy: focal lengths, pixels per radian of ``theta_d``.
        cx, cy: principal point, pixels (integer values at pixel centres).
        width_px, height_px: image size.
        rotation: 3x3 camera-to-arena rotation (columns: the camera's x, y, z axes in the arena frame).
        position_m: camera centre in the arena frame, metres.
        k1, k2, k3, k4: the Kannala-Brandt coefficients (``cv2.fisheye``'s ``D``).
        plane_z_m: height of the plane pixels map to (0 = floor).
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
    k3: float = 0.0
    k4: float = 0.0
    plane_z_m: float = 0.0

    def __post_init__(self) -> None:
        src = "FisheyeCamera"
        for name in ("fx", "fy"):
            object.__setattr__(self, name, check_positive_finite(src, name, getattr(self, name)))
        for name in ("cx", "cy", "k1", "k2", "k3", "k4", "plane_z_m"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ConfigError(f"{src}: field '{name}' = {short_repr(value)}: must be a finite number")
            object.__setattr__(self, name, float(value))
        check_image_size(src, self.width_px, self.height_px)
        r = np.asarray(self.rotation, dtype=float)
        c = np.asarray(self.position_m, dtype=float)
        if r.shape != (3, 3) or not np.isfinite(r).all() or not np.allclose(r @ r.T, np.eye(3), atol=1e-6):
            raise ConfigError(
                f"{src}: field 'rotation' = {short_repr(self.rotation)}: is not a rotation matrix"
            )
        if np.linalg.det(r) < 0:
            raise ConfigError(
                f"{src}: field 'rotation' = {short_repr(self.rotation)}: is not a rotation matrix"
            )
        if c.shape != (3,) or not np.isfinite(c).all() or not c[2] > self.plane_z_m:
            raise ConfigError(
                f"{src}: field 'position_m' = {short_repr(self.position_m)}: must be 3 finite numbers, above the plane"
            )
        if not r[2, 2] < 0:
            raise ConfigError(f"{src}: field 'rotation': the optical axis does not point down at the floor")
        object.__setattr__(self, "rotation", tuple(tuple(float(v) for v in row) for row in r))
        object.__setattr__(self, "position_m", tuple(float(v) for v in c))

    @classmethod
    def looking_down(
        cls,
        height_m: float,
        fov_deg: float,
        width_px: int,
        height_px: int,
        centre_m: tuple[float, float],
        yaw_deg: float = 0.0,
    ) -> FisheyeCamera:
        """An ideal equidistant fisheye (``k = 0``) straight down from ``height_m`` over ``centre_m``, whose
        ``fov_deg`` spans the image's shorter side (the image circle inscribed in the frame)."""
        check_positive_finite("fisheye", "height_m", height_m)
        if not (isinstance(fov_deg, int | float) and MIN_FOV_DEG <= fov_deg <= 360):
            raise ConfigError(f"fisheye: field 'fov_deg' = {short_repr(fov_deg)}: must be in [{MIN_FOV_DEG:g}, 360]")
        f = (min(width_px, height_px) / 2) / math.radians(fov_deg / 2)
        return cls(
            f,
            f,
            (width_px - 1) / 2,
            (height_px - 1) / 2,
            width_px,
            height_px,
            tuple(map(tuple, look_down_rotation(yaw_deg))),
            (float(centre_m[0]), float(centre_m[1]), float(height_m)),
        )

    def _r(self) -> np.ndarray:
        return np.asarray(self.rotation, dtype=float)

    def _theta_d(self, theta: np.ndarray) -> np.ndarray:
        t2 = theta * theta
        return theta * (1 + t2 * (self.k1 + t2 * (self.k2 + t2 * (self.k3 + t2 * self.k4))))

    def _theta(self, theta_d: np.ndarray) -> np.ndarray:
        """Invert :meth:`_theta_d` by Newton steps from ``theta = theta_d``; NaN where it does not converge."""
        theta = theta_d.copy()
        for _ in range(UNDISTORT_MAX_ITERATIONS):
            t2 = theta * theta
            slope = 1 + t2 * (3 * self.k1 + t2 * (5 * self.k2 + t2 * (7 * self.k3 + t2 * 9 * self.k4)))
            with np.errstate(divide="ignore", invalid="ignore"):
                step = (self._theta_d(theta) - theta_d) / slope
            theta = theta - step
            if not np.nanmax(np.abs(step), initial=0.0) > UNDISTORT_TOLERANCE_RAD:
                break
        ok = np.isfinite(theta) & (np.abs(self._theta_d(theta) - theta_d) < 1e-9) & (theta >= 0)
        return np.where(ok, theta, np.nan)

    def theta_distorted(self, theta: np.ndarray) -> np.ndarray:
        """The distorted angle ``theta_d`` of ray angle(s) ``theta`` off the optical axis (radians)."""
        return self._theta_d(theta)

    def normalised_to_pixels(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Undistorted normalised coordinates ``(X_c / Z_c, Y_c / Z_c)`` of rays with ``Z_c > 0`` -> (N, 2)
        pixels."""
        r = np.hypot(x, y)
        with np.errstate(divide="ignore", invalid="ignore"):
            scale = np.where(r > 1e-12, self._theta_d(np.arctan(r)) / r, 1.0)
        return np.stack([self.fx * x * scale + self.cx, self.fy * y * scale + self.cy], axis=1)

    def pixels_to_normalised(
        self, points_px: np.ndarray, max_angle_rad: float = MAX_FLOOR_ANGLE_RAD
    ) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) pixels -> undistorted normalised ``(x, y)`` of their rays; NaN at or past ``max_angle_rad``
        off the axis (radians) and where the undistortion does not converge."""
        p = as_points(points_px)
        xd, yd = (p[:, 0] - self.cx) / self.fx, (p[:, 1] - self.cy) / self.fy
        theta_d = np.hypot(xd, yd)
        theta = self._theta(theta_d)
        theta = np.where(theta < max_angle_rad, theta, np.nan)
        with np.errstate(divide="ignore", invalid="ignore"):
            scale = np.where(theta_d > 1e-12, np.tan(theta) / theta_d, 1.0)
        return xd * scale, yd * scale

    def metres_to_pixels(self, points_m: np.ndarray) -> np.ndarray:
        p = as_points(points_m)
        world = np.column_stack([p, np.full(len(p), self.plane_z_m)])
        cam = (world - np.asarray(self.position_m)) @ self._r()  # R^T (X - C), row-wise
        radial = np.hypot(cam[:, 0], cam[:, 1])
        theta_d = self._theta_d(np.arctan2(radial, cam[:, 2]))
        with np.errstate(divide="ignore", invalid="ignore"):
            scale = np.where(radial > 0, theta_d / radial, 0.0)
        return np.stack(
            [self.fx * cam[:, 0] * scale + self.cx, self.fy * cam[:, 1] * scale + self.cy], axis=1
        )

    def pixels_to_metres(self, points_px: np.ndarray) -> np.ndarray:
        x, y = self.pixels_to_normalised(points_px)
        rays = np.column_stack([x, y, np.ones_like(x)]) @ self._r().T  # R d, row-wise
        c = np.asarray(self.position_m)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (self.plane_z_m - c[2]) / rays[:, 2]
        s = np.where(s > 0, s, np.nan)
        return c[:2] + rays[:, :2] * s[:, None]

    def floor_disc_radius_m(self, max_angle_deg: float = 75.0) -> float:
        """Radius (m) of the floor disc below the camera seen at most ``max_angle_deg`` off the axis and
        inside the image's inscribed circle."""
        rim_px = min(self.width_px, self.height_px) / 2
        theta = float(self._theta(np.array([rim_px / max(self.fx, self.fy)]))[0])
        theta = min(theta if math.isfinite(theta) else math.pi / 2, math.radians(max_angle_deg))
        return (self.position_m[2] - self.plane_z_m) * math.tan(theta)
