"""Rectification: any camera's image resampled to the planner's orthographic top view of the arena.

The planners and the scene readers work on a square top view of the arena (:func:`topview_camera`): the arena
``[0, W] x [0, H]`` metres keeps its aspect, its longer side fills the image and the shorter is centred, the
rest padded with the floor colour (never stretched). :func:`rectify_to_topview` samples the source image
through its camera at every top-view pixel (``k x k`` sub-samples per pixel, averaged, so a large image is not
aliased) and returns the view with its :class:`OrthoTopCamera`, so a plan drawn on it maps back to metres.
A camera whose view does not cover the arena, beyond a small tolerance, is a one-line :class:`InputError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from impedance_diffusion.errors import InputError
from impedance_diffusion.world.cameras import Camera, OrthoTopCamera, inside_image

#: Largest share of the arena the source camera may miss (filled with the floor colour), as a fraction.
DEFAULT_MAX_MISSING_FRACTION = 0.01
#: Most sub-samples per top-view pixel along each axis.
MAX_SUPERSAMPLE = 8
#: Largest top-view side accepted, pixels.
MAX_TOPVIEW_PX = 4096


def topview_camera(arena_m: tuple[float, float], size_px: int) -> OrthoTopCamera:
    """The square ``size_px`` top view of the arena ``[0, W] x [0, H]`` metres, aspect kept, centred.

    For a square arena this is exactly the scenario camera (the arena fills the image).
    """
    width_m, height_m = (float(v) for v in arena_m)
    side_m = max(width_m, height_m)
    origin_m = ((width_m - side_m) / 2, (height_m - side_m) / 2)
    return OrthoTopCamera(side_m, side_m, int(size_px), int(size_px), origin_m)


@dataclass(frozen=True)
class RectifiedView:
    """A camera's image resampled to the arena's top view.

    Attributes:
        image: (S, S, 3) uint8 top view.
        camera: its orthographic camera (pixels <-> arena metres).
        floor_rgb: the floor colour the padding (and any uncovered sliver) was filled with.
        missing_fraction: share of the arena the source camera did not see (at most the tolerance).
    """

    image: np.ndarray
    camera: OrthoTopCamera
    floor_rgb: tuple[int, int, int]
    missing_fraction: float


def _check_image(image: np.ndarray, camera: Camera) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8 or img.size == 0:
        raise InputError(f"image must be a non-empty (H, W, 3) uint8 array, got {img.dtype} {img.shape}")
    if img.shape[:2] != (camera.height_px, camera.width_px):
        raise InputError(
            f"the image is {img.shape[1]} x {img.shape[0]} px, its camera is for "
            f"{camera.width_px} x {camera.height_px} px"
        )
    return img


def _supersample(camera: Camera, out: OrthoTopCamera) -> int:
    """Sub-samples per top-view pixel along each axis: enough that each covers about one source pixel."""
    centre = out.pixels_to_metres(np.array([[(out.width_px - 1) / 2, (out.height_px - 1) / 2]]))
    here = camera.metres_to_pixels(centre)
    step_m = out.metres_per_pixel[0]
    moved = camera.metres_to_pixels(centre + np.array([[step_m, 0.0]]))
    source_px = float(np.linalg.norm(moved - here))
    if not math.isfinite(source_px):
        return 1
    return int(np.clip(math.ceil(source_px), 1, MAX_SUPERSAMPLE))


def _describe_missing(points_m: np.ndarray) -> str:
    lo, hi = points_m.min(axis=0), points_m.max(axis=0)
    return f"x {lo[0]:.2f}..{hi[0]:.2f} m, y {lo[1]:.2f}..{hi[1]:.2f} m"


def _coverage(camera: Camera, out: OrthoTopCamera, k: int, arena_m: tuple[float, float]):
    """Sub-sample points of the top view: metres (N, 2), on-arena mask, source pixels, seen mask, missed share."""
    size_px = out.width_px
    width_m, height_m = arena_m
    offsets = (np.arange(k) + 0.5) / k - 0.5
    v, u = np.mgrid[0:size_px, 0:size_px]
    sub_u = (u[:, :, None, None] + offsets[None, None, None, :]).repeat(k, axis=2)
    sub_v = (v[:, :, None, None] + offsets[None, None, :, None]).repeat(k, axis=3)
    points_px = np.stack([sub_u.ravel(), sub_v.ravel()], axis=1)  # (S * S * k * k, 2), pixel-major
    points_m = out.pixels_to_metres(points_px)
    on_arena = (
        (points_m[:, 0] >= 0)
        & (points_m[:, 0] <= width_m)
        & (points_m[:, 1] >= 0)
        & (points_m[:, 1] <= height_m)
    )
    with np.errstate(invalid="ignore"):
        source_px = camera.metres_to_pixels(points_m)
    seen = on_arena & inside_image(source_px, camera.width_px, camera.height_px)
    missing_fraction = float((on_arena & ~seen).sum()) / max(int(on_arena.sum()), 1)
    return points_m, on_arena, source_px, seen, missing_fraction


def _check_missing(points_m, on_arena, seen, missing_fraction, max_missing_fraction, arena_m) -> None:
    if missing_fraction > max_missing_fraction:
        raise InputError(
            f"the camera's view misses {100 * missing_fraction:.1f}% of the {arena_m[0]:g} x {arena_m[1]:g} m "
            f"arena ({_describe_missing(points_m[on_arena & ~seen])}); check --camera and --arena"
        )


def check_camera_covers(
    camera: Camera,
    arena_m: tuple[float, float],
    max_missing_fraction: float = DEFAULT_MAX_MISSING_FRACTION,
    size_px: int = 64,
) -> float:
    """The share of the arena ``camera`` misses, checked on a ``size_px`` top view (no image needed).

    Raises:
        InputError: the camera misses more than ``max_missing_fraction`` of the arena (how much and where).
    """
    width_m, height_m = (float(v) for v in arena_m)
    out = topview_camera((width_m, height_m), size_px)
    points_m, on_arena, _, seen, missing = _coverage(camera, out, 1, (width_m, height_m))
    _check_missing(points_m, on_arena, seen, missing, max_missing_fraction, (width_m, height_m))
    return missing


def rectify_to_topview(
    image: np.ndarray,
    camera: Camera,
    arena_m: tuple[float, float],
    size_px: int,
    *,
    floor_rgb: tuple[int, int, int] | None = None,
    max_missing_fraction: float = DEFAULT_MAX_MISSING_FRACTION,
) -> RectifiedView:
    """Resample ``image`` seen by ``camera`` to the arena's square top view of ``size_px`` pixels.

    Args:
        image: (H, W, 3) uint8, the camera's image.
        camera: the camera that took it (its size is the image size).
        arena_m: ``(width_m, height_m)`` of the arena ``[0, W] x [0, H]`` metres.
        size_px: side of the square top view (a planner's ``image_size_px``).
        floor_rgb: colour of the padding; None = the median colour the camera sees on the arena.
        max_missing_fraction: largest share of the arena the camera may miss.

    Returns:
        The :class:`RectifiedView`.

    Raises:
        InputError: a malformed image, an image whose size is not the camera's, or a camera that misses more
            than ``max_missing_fraction`` of the arena (the message says how much and where).
    """
    img = _check_image(image, camera)
    if (
        isinstance(size_px, bool)
        or not isinstance(size_px, int | np.integer)
        or not 1 <= size_px <= MAX_TOPVIEW_PX
    ):
        raise InputError(f"top view size {size_px!r}: must be an integer in [1, {MAX_TOPVIEW_PX}]")
    width_m, height_m = (float(v) for v in arena_m)
    out = topview_camera((width_m, height_m), int(size_px))
    k = _supersample(camera, out)
    points_m, on_arena, source_px, seen, missing_fraction = _coverage(camera, out, k, (width_m, height_m))
    _check_missing(points_m, on_arena, seen, missing_fraction, max_missing_fraction, (width_m, height_m))
    from scipy.ndimage import map_coordinates

    coords = np.stack([source_px[seen, 1], source_px[seen, 0]])
    samples = np.stack(
        [map_coordinates(img[:, :, c].astype(np.float64), coords, order=1, mode="nearest") for c in range(3)],
        axis=1,
    )
    if floor_rgb is None:
        floor = np.median(samples, axis=0) if len(samples) else np.full(3, 200.0)
    else:
        floor = np.asarray(floor_rgb, dtype=np.float64).reshape(3)
    colours = np.broadcast_to(floor, (len(points_m), 3)).copy()
    colours[seen] = samples
    view = colours.reshape(size_px, size_px, k * k, 3).mean(axis=2)
    floor_rgb_out = tuple(int(c) for c in np.clip(np.rint(floor), 0, 255))
    return RectifiedView(
        np.clip(np.rint(view), 0, 255).astype(np.uint8), out, floor_rgb_out, missing_fraction
    )  # type: ignore[arg-type]
