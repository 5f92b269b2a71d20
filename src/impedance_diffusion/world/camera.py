"""Cameras that map floor points (metres) to image pixels and back.

Pixel coordinates are ``(u, v)`` = (column, row) floats with integer values at pixel centres and ``v`` growing
downwards. Metric coordinates are ``(x, y)`` on a horizontal plane (the floor or the flight altitude), ``y`` up.
All mappings are vectorised: arrays of shape (N, 2) in, (N, 2) out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from impedance_diffusion.errors import ConfigError, InputError, short_repr


@runtime_checkable
class Camera(Protocol):
    """A mapping between a horizontal plane in metres and image pixels."""

    width_px: int
    height_px: int

    def metres_to_pixels(self, points_m: np.ndarray) -> np.ndarray:
        """(N, 2) metres -> (N, 2) pixels ``(u, v)``."""
        ...

    def pixels_to_metres(self, points_px: np.ndarray) -> np.ndarray:
        """(N, 2) pixels ``(u, v)`` -> (N, 2) metres on the camera's plane."""
        ...


def _as_points(points: np.ndarray) -> np.ndarray:
    return np.asarray(points, dtype=float).reshape(-1, 2)


def pixel_grid(width_px: int, height_px: int) -> np.ndarray:
    """(H * W, 2) pixel centres ``(u, v)`` in row-major order."""
    v, u = np.mgrid[0:height_px, 0:width_px]
    return np.stack([u.ravel(), v.ravel()], axis=1).astype(float)


@dataclass(frozen=True)
class OrthoTopCamera:
    """Orthographic top view: the arena ``[0, W] x [0, H]`` metres fills the image exactly."""

    arena_width_m: float
    arena_height_m: float
    width_px: int = 64
    height_px: int = 64

    def __post_init__(self) -> None:
        for name in ("arena_width_m", "arena_height_m", "width_px", "height_px"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ConfigError(
                    f"OrthoTopCamera: field '{name}' = {short_repr(value)}: must be a positive number"
                )

    @property
    def metres_per_pixel(self) -> tuple[float, float]:
        return self.arena_width_m / self.width_px, self.arena_height_m / self.height_px

    def metres_to_pixels(self, points_m: np.ndarray) -> np.ndarray:
        p = _as_points(points_m)
        sx, sy = self.metres_per_pixel
        return np.stack([p[:, 0] / sx - 0.5, (self.arena_height_m - p[:, 1]) / sy - 0.5], axis=1)

    def pixels_to_metres(self, points_px: np.ndarray) -> np.ndarray:
        p = _as_points(points_px)
        sx, sy = self.metres_per_pixel
        return np.stack([(p[:, 0] + 0.5) * sx, self.arena_height_m - (p[:, 1] + 0.5) * sy], axis=1)


@dataclass(frozen=True)
class PinholeCeilingCamera:
    """A ceiling camera looking straight down, as in the authors' lab (4.4 m, 78 deg diagonal, 1920x1080).

    Attributes:
        height_m: camera height above the floor.
        diagonal_fov_deg: diagonal field of view.
        width_px, height_px: image size.
        centre_m: floor point below the camera (the principal point's ground position).
        plane_z_m: height of the plane that pixels map to (0 = floor; 1.0 = the flight altitude).
    """

    height_m: float = 4.4
    diagonal_fov_deg: float = 78.0
    width_px: int = 1920
    height_px: int = 1080
    centre_m: tuple[float, float] = (1.75, 1.75)
    plane_z_m: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.height_m) and self.height_m > 0):
            raise ConfigError(
                f"PinholeCeilingCamera: field 'height_m' = {short_repr(self.height_m)}: must be > 0"
            )
        if not (0 < self.diagonal_fov_deg < 180):
            raise ConfigError(
                f"PinholeCeilingCamera: field 'diagonal_fov_deg' = {short_repr(self.diagonal_fov_deg)}: "
                "must be in (0, 180)"
            )
        if not (0 <= self.plane_z_m < self.height_m):
            raise ConfigError(
                f"PinholeCeilingCamera: field 'plane_z_m' = {short_repr(self.plane_z_m)}: must be in [0, height_m)"
            )
        for name in ("width_px", "height_px"):
            if getattr(self, name) <= 0:
                raise ConfigError(
                    f"PinholeCeilingCamera: field '{name}' = {short_repr(getattr(self, name))}: must be > 0"
                )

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

    def metres_to_pixels(self, points_m: np.ndarray) -> np.ndarray:
        p = _as_points(points_m)
        f, (cu, cv), depth = self.focal_px, self.principal_point_px, self._depth_m()
        u = cu + f * (p[:, 0] - self.centre_m[0]) / depth
        v = cv - f * (p[:, 1] - self.centre_m[1]) / depth
        return np.stack([u, v], axis=1)

    def pixels_to_metres(self, points_px: np.ndarray) -> np.ndarray:
        p = _as_points(points_px)
        f, (cu, cv), depth = self.focal_px, self.principal_point_px, self._depth_m()
        x = self.centre_m[0] + (p[:, 0] - cu) * depth / f
        y = self.centre_m[1] - (p[:, 1] - cv) * depth / f
        return np.stack([x, y], axis=1)

    def floor_footprint_m(self) -> tuple[float, float]:
        """Width and height (metres) of the plane area the image covers."""
        f, depth = self.focal_px, self._depth_m()
        return self.width_px * depth / f, self.height_px * depth / f


@dataclass(frozen=True)
class HomographyCamera:
    """A plane-to-image homography, e.g. fitted to four marked floor points of a user's own photo.

    ``matrix`` maps homogeneous metres ``(x, y, 1)`` to homogeneous pixels.
    """

    matrix: tuple[tuple[float, float, float], ...]
    width_px: int
    height_px: int

    @classmethod
    def from_correspondences(
        cls, points_px: np.ndarray, points_m: np.ndarray, width_px: int, height_px: int
    ) -> HomographyCamera:
        """Fit the homography from >= 4 pixel/metre correspondences (DLT, least squares when more than 4)."""
        px, pm = _as_points(points_px), _as_points(points_m)
        if px.shape[0] < 4 or px.shape != pm.shape:
            raise InputError(
                f"homography: need at least 4 matching pixel/metre points, got {px.shape[0]} and {pm.shape[0]}"
            )
        if not (np.isfinite(px).all() and np.isfinite(pm).all()):
            raise InputError("homography: points must be finite")
        rows = []
        for (u, v), (x, y) in zip(px, pm, strict=True):
            rows.append([x, y, 1, 0, 0, 0, -u * x, -u * y, -u])
            rows.append([0, 0, 0, x, y, 1, -v * x, -v * y, -v])
        a = np.asarray(rows)
        _, singular, vt = np.linalg.svd(a)
        if singular[-2] < 1e-9 * singular[0]:
            raise InputError("homography: the points are degenerate (three or more collinear)")
        h = vt[-1].reshape(3, 3)
        h = h / h[2, 2]
        return cls(tuple(tuple(float(c) for c in row) for row in h), int(width_px), int(height_px))

    def _matrix(self) -> np.ndarray:
        return np.asarray(self.matrix, dtype=float)

    @staticmethod
    def _apply(h: np.ndarray, points: np.ndarray) -> np.ndarray:
        homog = np.hstack([points, np.ones((points.shape[0], 1))]) @ h.T
        return homog[:, :2] / homog[:, 2:3]

    def metres_to_pixels(self, points_m: np.ndarray) -> np.ndarray:
        return self._apply(self._matrix(), _as_points(points_m))

    def pixels_to_metres(self, points_px: np.ndarray) -> np.ndarray:
        return self._apply(np.linalg.inv(self._matrix()), _as_points(points_px))


def local_metres_per_pixel(camera: Camera) -> np.ndarray:
    """(H, W) approximate pixel size in metres at every pixel (for anti-aliasing and inflation)."""
    grid = pixel_grid(camera.width_px, camera.height_px)
    here = camera.pixels_to_metres(grid)
    right = camera.pixels_to_metres(grid + np.array([1.0, 0.0]))
    down = camera.pixels_to_metres(grid + np.array([0.0, 1.0]))
    a, b = right - here, down - here
    size = np.sqrt(np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
    return size.reshape(camera.height_px, camera.width_px)
