"""The camera protocol and helpers every camera shares.

Pixel coordinates are ``(u, v)`` = (column, row) floats with integer values at pixel centres and ``v`` growing
downwards; an image of W x H pixels spans ``[-0.5, W - 0.5] x [-0.5, H - 0.5]``. Metric coordinates are
``(x, y)`` on a horizontal plane (the floor or the flight altitude) in the arena frame, ``y`` up. All mappings
are vectorised: arrays of shape (N, 2) in, (N, 2) out. A point a camera cannot map (a pixel whose ray misses
the floor, a floor point behind the camera) comes back as NaN.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np

from impedance_diffusion.errors import ConfigError, short_repr

#: Largest image side a camera accepts, pixels.
MAX_IMAGE_SIDE_PX = 20_000


@runtime_checkable
class Camera(Protocol):
    """A mapping between a horizontal plane in metres and image pixels: which floor metres a pixel sees, and back."""

    width_px: int
    height_px: int

    def metres_to_pixels(self, points_m: np.ndarray) -> np.ndarray:
        """(N, 2) metres -> (N, 2) pixels ``(u, v)``."""
        ...

    def pixels_to_metres(self, points_px: np.ndarray) -> np.ndarray:
        """(N, 2) pixels ``(u, v)`` -> (N, 2) metres on the camera's plane."""
        ...


def as_points(points: np.ndarray) -> np.ndarray:
    """``points`` as a float (N, 2) array."""
    return np.asarray(points, dtype=float).reshape(-1, 2)


#: Narrowest field of view a camera may have, degrees (below it the focal length overflows; no real lens is
#: this narrow).
MIN_FOV_DEG = 0.1


def check_image_size(source: str, width_px: object, height_px: object) -> tuple[int, int]:
    """Validate an image size: two integers in [1, :data:`MAX_IMAGE_SIDE_PX`].

    Raises:
        ConfigError: naming the field and the value.
    """
    for name, value in (("width_px", width_px), ("height_px", height_px)):
        if (
            isinstance(value, bool)
            or not isinstance(value, int | np.integer)
            or not 1 <= value <= MAX_IMAGE_SIDE_PX
        ):
            raise ConfigError(
                f"{source}: field '{name}' = {short_repr(value)}: must be an integer in [1, {MAX_IMAGE_SIDE_PX}]"
            )
    return int(width_px), int(height_px)  # type: ignore[arg-type]


def check_positive_finite(source: str, name: str, value: object) -> float:
    """``value`` as a float when it is a finite number > 0, else a one-line :class:`ConfigError`."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ConfigError(f"{source}: field '{name}' = {short_repr(value)}: must be a positive number")
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{source}: field '{name}' = {short_repr(value)}: must be a positive number")
    return float(value)


def pixel_grid(width_px: int, height_px: int) -> np.ndarray:
    """(H * W, 2) pixel centres ``(u, v)`` in row-major order."""
    v, u = np.mgrid[0:height_px, 0:width_px]
    return np.stack([u.ravel(), v.ravel()], axis=1).astype(float)


def image_outline_px(width_px: int, height_px: int, per_side: int = 16) -> np.ndarray:
    """(4 * per_side, 2) points along the image border (the outer pixel edges), clockwise from the top left."""
    t = np.linspace(0.0, 1.0, per_side, endpoint=False)
    left, right, top, bottom = -0.5, width_px - 0.5, -0.5, height_px - 0.5
    u_span, v_span = right - left, bottom - top
    return np.concatenate(
        [
            np.stack([left + t * u_span, np.full_like(t, top)], axis=1),
            np.stack([np.full_like(t, right), top + t * v_span], axis=1),
            np.stack([right - t * u_span, np.full_like(t, bottom)], axis=1),
            np.stack([np.full_like(t, left), bottom - t * v_span], axis=1),
        ]
    )


def inside_image(points_px: np.ndarray, width_px: int, height_px: int) -> np.ndarray:
    """(N,) bool: finite pixels within the image's extent ``[-0.5, W - 0.5] x [-0.5, H - 0.5]``."""
    p = as_points(points_px)
    with np.errstate(invalid="ignore"):
        return (
            np.isfinite(p).all(axis=1)
            & (p[:, 0] >= -0.5)
            & (p[:, 0] <= width_px - 0.5)
            & (p[:, 1] >= -0.5)
            & (p[:, 1] <= height_px - 0.5)
        )


def local_metres_per_pixel(camera: Camera) -> np.ndarray:
    """(H, W) approximate pixel size in metres at every pixel (for anti-aliasing and inflation)."""
    grid = pixel_grid(camera.width_px, camera.height_px)
    here = camera.pixels_to_metres(grid)
    right = camera.pixels_to_metres(grid + np.array([1.0, 0.0]))
    down = camera.pixels_to_metres(grid + np.array([0.0, 1.0]))
    a, b = right - here, down - here
    size = np.sqrt(np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
    return size.reshape(camera.height_px, camera.width_px)
