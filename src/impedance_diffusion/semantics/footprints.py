"""Obstacle footprints from the image: free-space segmentation, connected components, disc and box fits.

Every pixel whose floor point lies inside the arena is compared with a floor colour model estimated from the
image itself. The default model (``floor_model="local"``) is the per-channel running median over a window of
``floor_window_m`` on the floor: an obstacle smaller than half the window does not move the median, a step
between two floor materials (a mat on a carpet, tiles next to wood) stays a step, and the brightness gradient
and colour cast of a real camera are absorbed. The ``"plane"`` model is one per-channel plane ``a + b u + c v``
over the arena (fitted robustly: median, then the pixels near it, refitted). A pixel is *not floor* when it is
darker than ``darker_ratio`` times the local floor brightness (a soft shadow darkens by at most about a quarter,
so it stays floor), brighter than ``brighter_ratio`` times it, or off the floor's chromaticity by more than
``chroma_distance``; on a textured floor (wood grain, carpet, mottled concrete) each threshold is widened to
``texture_factor`` times the floor's own local spread (the running median of the pixels' deviation from the
model), so the texture's own contrast is floor. Pixels of the lens's dark rim (near-black regions touching the
image border, as a fisheye or a vignetted corner shows) are not floor seen and are never segmented.

The mask is opened (speckles of noise removed), its holes filled, and cut into 8-connected
components; components smaller than ``min_area_m2`` are dropped. A strip of ``border_margin_m`` along the arena
edge is ignored, components lying mostly within ``edge_band_m`` of the edge lose their pixels in that band
and those lying wholly within it are dropped, so a camera that sees slightly past the edge (a tilt) or a
border strip does not turn into an obstacle ringing the arena.

With a ``background`` (the same fixed camera's view of the empty arena) the floor colour model is not used:
the not-floor mask is the change mask of :mod:`impedance_diffusion.semantics.change_mask` (what differs from
the empty arena), so floor texture that is the same in both shots is floor however it looks; the components,
the area floor and the edge band are as without it.

Metres come from the camera: each component's pixel centres are mapped with ``pixels_to_metres`` onto the
camera's plane. The renders draw every obstacle as its floor footprint, so the component *is* the footprint;
with a real pinhole camera the top of a tall object projects outward from the nadir, and the fitted footprint
is then the union of its base and its top (larger than the base: a conservative error). Fits:

* :func:`fit_disc`: centre = area-weighted centroid, radius = the area-equivalent radius ``sqrt(A / pi)``
  (cylinders, humans);
* :func:`fit_box`: the minimum-area rectangle of the component's convex hull, grown by half a pixel (chairs,
  trolleys, walls, unknown obstacles; a gate's posts and bar: see :func:`fit_gate`).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.spatial import ConvexHull, QhullError

from impedance_diffusion.errors import ConfigError, short_repr
from impedance_diffusion.semantics.change_mask import ChangeMaskConfig, change_mask
from impedance_diffusion.world.cameras import PinholeCeilingCamera
from impedance_diffusion.world.scenario import Arena

#: The floor colour models of :class:`SegmentationConfig`.
FLOOR_MODELS = ("local", "plane")
#: The local floor model is computed on a grid this many cells across its window (then upsampled).
_WINDOW_CELLS = 24


@dataclass(frozen=True)
class SegmentationConfig:
    """Thresholds of the floor / not-floor decision and of the components kept.

    Attributes:
        darker_ratio: a pixel darker than this fraction of the local floor brightness is not floor.
        brighter_ratio: a pixel brighter than this multiple of the local floor brightness is not floor.
        chroma_distance: a pixel whose chromaticity ``rgb / (r + g + b)`` is farther than this (Euclidean)
            from the floor's is not floor.
        min_area_m2: components smaller than this (floor area, m^2) are noise.
        border_margin_m: width of the strip along the arena edge that is not segmented, m.
        edge_band_m: a component lying wholly within this distance of the arena edge is the dark floor
            outside the arena seen by a slightly misplaced camera, and is dropped, m.
        opening_px: side of the square structuring element that removes speckles, pixels (1: none).
        max_fit_pixels: the floor plane is fitted on at most this many pixels (evenly subsampled).
        floor_model: ``"local"`` (running median over ``floor_window_m``) or ``"plane"`` (one plane per
            channel over the arena).
        floor_window_m: side of the local model's window on the floor, m.
        texture_factor: each threshold is at least this many times the floor's local spread (0: fixed).
        rim_max_value: pixels whose brightest channel is at most this, in regions touching the image border,
            are the lens's dark rim and are not segmented (-1: none).
        change: the comparison with an empty-arena background, when one is given.
    """

    darker_ratio: float = 0.70
    brighter_ratio: float = 1.25
    chroma_distance: float = 0.045
    min_area_m2: float = 0.006
    border_margin_m: float = 0.05
    edge_band_m: float = 0.15
    opening_px: int = 3
    max_fit_pixels: int = 200_000
    floor_model: str = "local"
    floor_window_m: float = 3.0
    texture_factor: float = 3.0
    rim_max_value: int = 16
    change: ChangeMaskConfig = field(default_factory=ChangeMaskConfig)

    def __post_init__(self) -> None:
        if not isinstance(self.change, ChangeMaskConfig):
            raise ConfigError(
                f"SegmentationConfig: field 'change' = {short_repr(self.change)}: must be a ChangeMaskConfig"
            )
        checks = {
            "darker_ratio": 0.0 < self.darker_ratio < 1.0,
            "brighter_ratio": 1.0 < self.brighter_ratio < 10.0,
            "chroma_distance": 0.0 < self.chroma_distance < 1.0,
            "min_area_m2": 0.0 <= self.min_area_m2 < 100.0,
            "border_margin_m": 0.0 <= self.border_margin_m < 10.0,
            "edge_band_m": 0.0 <= self.edge_band_m < 10.0,
            "opening_px": isinstance(self.opening_px, int) and 1 <= self.opening_px <= 15,
            "max_fit_pixels": isinstance(self.max_fit_pixels, int) and self.max_fit_pixels >= 100,
            "floor_model": self.floor_model in FLOOR_MODELS,
            "floor_window_m": isinstance(self.floor_window_m, int | float)
            and 0.05 <= self.floor_window_m <= 100,
            "texture_factor": isinstance(self.texture_factor, int | float)
            and 0.0 <= self.texture_factor <= 20,
            "rim_max_value": isinstance(self.rim_max_value, int) and -1 <= self.rim_max_value <= 254,
        }
        for name, ok in checks.items():
            value = getattr(self, name)
            if not ok or (isinstance(value, float) and not math.isfinite(value)):
                raise ConfigError(f"SegmentationConfig: field '{name}' = {short_repr(value)}: out of range")


@dataclass(frozen=True)
class Component:
    """One connected region of not-floor pixels.

    Attributes:
        label: its label in :attr:`Segmentation.labels` (1-based).
        pixels_uv: (P, 2) pixel centres ``(u, v)``.
        points_m: (P, 2) the same pixels on the camera's plane, metres.
        pixel_area_m2: (P,) floor area of each pixel, m^2.
        inscribed_radius_m: radius of the largest disc inside the component (its half thickness), m; a tape
            line or a cable is thin however long it is.
    """

    label: int
    pixels_uv: np.ndarray
    points_m: np.ndarray
    pixel_area_m2: np.ndarray
    inscribed_radius_m: float = math.inf

    @property
    def area_m2(self) -> float:
        return float(self.pixel_area_m2.sum())

    @property
    def centroid_m(self) -> np.ndarray:
        """(2,) area-weighted centroid, metres."""
        w = self.pixel_area_m2
        return (self.points_m * w[:, None]).sum(axis=0) / max(float(w.sum()), 1e-300)

    @property
    def pixel_size_m(self) -> float:
        """Typical side of one pixel on the floor, metres."""
        return float(math.sqrt(float(np.median(self.pixel_area_m2))))

    def subset(self, keep: np.ndarray) -> Component:
        """The component restricted to the pixels where ``keep`` (P,) is True."""
        return Component(
            self.label,
            self.pixels_uv[keep],
            self.points_m[keep],
            self.pixel_area_m2[keep],
            self.inscribed_radius_m,
        )


@dataclass(frozen=True)
class Segmentation:
    """Result of :func:`segment_obstacles`.

    Attributes:
        mask: (H, W) bool, not floor (after opening and hole filling), inside the segmented arena.
        labels: (H, W) int, 0 = floor or ignored, k = component k.
        components: the kept components (area >= ``min_area_m2``), by label.
        floor_rgb: (H, W, 3) float, the floor colour model (the background itself when one was given).
        arena_mask: (H, W) bool, pixels whose floor point lies in the arena shrunk by the border margin.
        arena_area_m2: floor area of those pixels, m^2.
    """

    mask: np.ndarray
    labels: np.ndarray
    components: tuple[Component, ...]
    floor_rgb: np.ndarray
    arena_mask: np.ndarray
    arena_area_m2: float = 0.0


def _pixel_areas_m2(camera, uv: np.ndarray) -> np.ndarray:
    """(N,) floor area of the pixels at ``uv`` (N, 2), from the camera's local Jacobian."""
    here = camera.pixels_to_metres(uv)
    a = camera.pixels_to_metres(uv + np.array([1.0, 0.0])) - here
    b = camera.pixels_to_metres(uv + np.array([0.0, 1.0])) - here
    return np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])


def _fit_floor(rgb: np.ndarray, uv: np.ndarray, config: SegmentationConfig) -> np.ndarray:
    """Per-channel plane coefficients (3, 3) of the floor colour over the arena pixels ``rgb`` (N, 3)."""
    step = max(1, len(rgb) // config.max_fit_pixels)
    sample, where = rgb[::step], uv[::step]
    scale = max(float(np.abs(uv).max()), 1.0)
    design = np.column_stack([np.ones(len(where)), where / scale])
    model = np.zeros((3, 3))
    model[0] = np.median(sample, axis=0)
    for _ in range(3):
        floor = design @ model
        ratio = sample.mean(axis=1) / np.maximum(floor.mean(axis=1), 1.0)
        near = (np.abs(ratio - 1.0) < 0.12) & (_chroma_gap(sample, floor) < config.chroma_distance)
        if np.count_nonzero(near) < 10:
            break
        model = np.linalg.lstsq(design[near], sample[near], rcond=None)[0]
    model[1:] /= scale
    return model


def _block_mean(array: np.ndarray, factor: int) -> np.ndarray:
    """(ceil(H / f), ceil(W / f), ...) means of ``factor`` x ``factor`` blocks (edge blocks padded by repetition)."""
    h, w = array.shape[:2]
    ph, pw = -h % factor, -w % factor
    pad = [(0, ph), (0, pw)] + [(0, 0)] * (array.ndim - 2)
    a = np.pad(array, pad, mode="edge")
    shape = (a.shape[0] // factor, factor, a.shape[1] // factor, factor, *a.shape[2:])
    return a.reshape(shape).mean(axis=(1, 3))


def _nearest_matching_cell(
    image: np.ndarray, floor: np.ndarray, spread: np.ndarray, factor: int
) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel, the floor colour (and spread) of the grid cell among its own and its 8 neighbours whose
    colour is nearest the pixel's: a step between two floor materials stays sharp at pixel resolution."""
    h, w = image.shape[:2]
    rows = np.minimum(np.arange(h) // factor, floor.shape[0] - 1)
    cols = np.minimum(np.arange(w) // factor, floor.shape[1] - 1)
    pixel = image.astype(np.float32)
    best_rgb = np.empty((h, w, 3), np.float32)
    best_spread = np.empty((h, w), np.float32)
    best_gap = np.full((h, w), np.inf, np.float32)
    floor32, spread32 = floor.astype(np.float32), spread.astype(np.float32)
    for dr in (-1, 0, 1):
        r = np.clip(rows + dr, 0, floor.shape[0] - 1)
        for dc in (-1, 0, 1):
            c = np.clip(cols + dc, 0, floor.shape[1] - 1)
            candidate = floor32[r[:, None], c[None, :]]
            gap = np.abs(pixel - candidate).sum(axis=-1)
            better = gap < best_gap
            best_gap[better] = gap[better]
            best_rgb[better] = candidate[better]
            best_spread[better] = spread32[r[:, None], c[None, :]][better]
    return best_rgb.astype(float), best_spread.astype(float)


def _nan_median_filter(grid: np.ndarray, size: int) -> np.ndarray:
    """Running median over ``size`` x ``size`` cells ignoring NaN cells; a window of NaN only takes the
    median of the whole grid."""
    with warnings.catch_warnings():  # windows wholly outside the floor
        warnings.simplefilter("ignore", RuntimeWarning)
        out = ndimage.generic_filter(grid, np.nanmedian, size=size, mode="constant", cval=np.nan)
    return np.where(np.isfinite(out), out, np.nanmedian(grid))


def local_floor_model(
    image: np.ndarray, inside: np.ndarray, pixel_m: float, window_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """The floor's colour and texture spread at every pixel, from a running median over the floor.

    Args:
        image: (H, W, 3) RGB (any numeric type).
        inside: (H, W) bool, the pixels the model is estimated from (the arena's floor); the medians ignore
            the rest.
        pixel_m: typical side of a pixel on the floor, m.
        window_m: side of the median window on the floor, m.

    Returns:
        ``(floor_rgb (H, W, 3) float, spread (H, W) float)``: the running median colour and the running median
        of the pixels' relative brightness deviation from it, computed on a grid of about
        ``_WINDOW_CELLS`` cells per window; each pixel takes the value of the cell, among its own and the 8
        around it, whose colour is nearest its own (so a floor step stays sharp).
    """
    h, w = inside.shape
    window_px = max(window_m / max(pixel_m, 1e-9), 3.0)
    factor = max(1, int(window_px // _WINDOW_CELLS))
    small = _block_mean(image.astype(float), factor)
    small_in = _block_mean(inside.astype(float), factor) > 0.5
    if not small_in.any():
        small_in[:] = True
    small[~small_in] = np.nan  # unseen cells take no part in the medians
    size = max(3, int(round(window_px / factor)) | 1)
    floor = np.stack([_nan_median_filter(small[..., c], size) for c in range(3)], -1)
    rows = np.minimum(np.arange(h) // factor, floor.shape[0] - 1)
    cols = np.minimum(np.arange(w) // factor, floor.shape[1] - 1)
    floor_lum = floor.mean(axis=-1)[rows[:, None], cols[None, :]]
    deviation = np.abs(image.mean(axis=-1) / np.maximum(floor_lum, 1.0) - 1.0)  # per pixel: the texture
    deviation = np.where(small_in, _block_mean(deviation, factor), np.nan)
    spread = _nan_median_filter(deviation, size)
    return _nearest_matching_cell(image, floor, spread, factor)


def dark_rim(image: np.ndarray, max_value: int) -> np.ndarray:
    """(H, W) bool: near-black regions (every channel <= ``max_value``) that touch the image border."""
    dark = image.max(axis=2) <= max_value
    labels, count = ndimage.label(dark)
    if not count:
        return dark
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    return np.isin(labels, border[border > 0])


def _in_edge_band(points_m: np.ndarray, arena: Arena, band_m: float) -> bool:
    """Whether every point (N, 2) lies within ``band_m`` of the arena's edge."""
    if band_m <= 0:
        return False
    edge = np.minimum.reduce(
        [points_m[:, 0], arena.width_m - points_m[:, 0], points_m[:, 1], arena.height_m - points_m[:, 1]]
    )
    return bool((edge < band_m).all())


def _without_edge_hugging_band(
    mask: np.ndarray, floor_m: np.ndarray, arena: Arena, band_m: float
) -> np.ndarray:
    """``mask`` (H, W) without the edge-band pixels of components lying mostly within ``band_m`` of the edge.

    Such a component is the arena's edge seen past (a border strip, the floor beyond a slightly misplaced
    camera's edge) with whatever touches it; what remains of it once the band is cut away is kept.
    """
    if band_m <= 0 or not mask.any():
        return mask
    with np.errstate(invalid="ignore"):
        edge = np.minimum.reduce(
            [floor_m[:, 0], arena.width_m - floor_m[:, 0], floor_m[:, 1], arena.height_m - floor_m[:, 1]]
        )
    band = (np.nan_to_num(edge, nan=np.inf) < band_m).reshape(mask.shape)
    labels, count = ndimage.label(mask, structure=np.ones((3, 3), dtype=int))
    share = np.bincount(labels.ravel(), band.ravel(), count + 1) / np.maximum(np.bincount(labels.ravel()), 1)
    hugging = share > 0.5
    hugging[0] = False
    return mask & ~(hugging[labels] & band)


def _chroma_gap(rgb: np.ndarray, floor: np.ndarray) -> np.ndarray:
    c1 = rgb / np.maximum(rgb.sum(axis=1, keepdims=True), 1.0)
    c2 = floor / np.maximum(floor.sum(axis=1, keepdims=True), 1.0)
    return np.linalg.norm(c1 - c2, axis=1)


def segment_obstacles(
    image: np.ndarray,
    camera,
    arena: Arena,
    config: SegmentationConfig | None = None,
    background: np.ndarray | None = None,
) -> Segmentation:
    """Segment the not-floor pixels of ``image`` inside ``arena`` and cut them into components.

    Args:
        image: (H, W, 3) uint8 RGB, the camera's image (``camera.width_px`` x ``camera.height_px``).
        camera: any camera of the package (``pixels_to_metres``; pixels it cannot map are NaN and ignored).
        arena: the floor; only pixels seeing it (minus the border margin) are segmented.
        config: thresholds (defaults when None).
        background: (H, W, 3) uint8, the same camera's view of the empty arena, or None; given, the
            not-floor mask is what differs from it (the change mask) instead of the floor colour model.

    Returns:
        The mask, the labelled components and the floor model.

    Raises:
        InputError: a background of another size than the image.
    """
    config = config or SegmentationConfig()
    h, w = image.shape[:2]
    v, u = np.mgrid[0:h, 0:w]
    uv = np.stack([u.ravel(), v.ravel()], axis=1).astype(float)
    floor_m = camera.pixels_to_metres(uv)
    finite = np.isfinite(floor_m).all(axis=1)
    inside = np.zeros(h * w, dtype=bool)
    inside[finite] = arena.contains(floor_m[finite], margin_m=config.border_margin_m)
    if config.rim_max_value >= 0:
        inside &= ~dark_rim(image, config.rim_max_value).ravel()
    sampled = uv[inside][:: max(1, int(inside.sum()) // 4000)]
    arena_area_m2 = (
        float(np.mean(_pixel_areas_m2(camera, sampled))) * int(inside.sum()) if sampled.size else 0.0
    )
    rgb = image.reshape(-1, 3).astype(float)
    floor_rgb = np.zeros((h * w, 3))
    mask = np.zeros(h * w, dtype=bool)
    if background is not None:
        mask2d = change_mask(image, background, inside.reshape(h, w), config.change)
        floor_rgb = background.reshape(-1, 3).astype(float)
    elif np.count_nonzero(inside) >= 10:
        spread_in = np.zeros(int(inside.sum()))
        if config.floor_model == "local":
            pixel_m = math.sqrt(arena_area_m2 / np.count_nonzero(inside))
            local, spread = local_floor_model(image, inside.reshape(h, w), pixel_m, config.floor_window_m)
            floor_in = local.reshape(-1, 3)[inside]
            spread_in = spread.ravel()[inside]
        else:
            model = _fit_floor(rgb[inside], uv[inside], config)
            floor_in = np.column_stack([np.ones(int(inside.sum())), uv[inside]]) @ model
        floor_rgb[inside] = floor_in
        widen = config.texture_factor * spread_in
        ratio = rgb[inside].mean(axis=1) / np.maximum(floor_in.mean(axis=1), 1.0)
        mask[inside] = (
            (ratio < np.minimum(config.darker_ratio, 1.0 - widen))
            | (ratio > np.maximum(config.brighter_ratio, 1.0 + widen))
            | (_chroma_gap(rgb[inside], floor_in) > config.chroma_distance)
        )
    if background is None:
        mask2d = mask.reshape(h, w)
        if config.opening_px > 1:
            mask2d = ndimage.binary_opening(mask2d, structure=np.ones((config.opening_px, config.opening_px)))
        mask2d = ndimage.binary_fill_holes(mask2d) & inside.reshape(h, w)
    mask2d = _without_edge_hugging_band(mask2d, floor_m, arena, config.edge_band_m)
    labels, count = ndimage.label(mask2d, structure=np.ones((3, 3), dtype=int))
    components = []
    if count:
        depth_px = ndimage.distance_transform_edt(mask2d).ravel()
        flat = labels.ravel()
        order = np.argsort(flat, kind="stable")
        bounds = np.searchsorted(flat[order], np.arange(1, count + 2))
        for k in range(1, count + 1):
            idx = order[bounds[k - 1] : bounds[k]]
            areas = _pixel_areas_m2(camera, uv[idx])
            if float(areas.sum()) < config.min_area_m2 or _in_edge_band(
                floor_m[idx], arena, config.edge_band_m
            ):
                flat[idx] = 0
                continue
            radius_m = (float(depth_px[idx].max()) - 0.5) * math.sqrt(float(np.median(areas)))
            components.append(Component(k, uv[idx], floor_m[idx], areas, radius_m))
        labels = flat.reshape(h, w)
    return Segmentation(
        mask2d, labels, tuple(components), floor_rgb.reshape(h, w, 3), inside.reshape(h, w), arena_area_m2
    )


@dataclass(frozen=True)
class DiscFit:
    """A disc footprint: centre and radius, metres."""

    x_m: float
    y_m: float
    radius_m: float


@dataclass(frozen=True)
class BoxFit:
    """An oriented box footprint: centre, full extents along the local axes, yaw (length >= width)."""

    x_m: float
    y_m: float
    length_m: float
    width_m: float
    yaw_rad: float


def fit_disc(component: Component) -> DiscFit:
    """Centroid and area-equivalent radius of ``component``."""
    cx, cy = component.centroid_m
    return DiscFit(float(cx), float(cy), float(math.sqrt(component.area_m2 / math.pi)))


def fit_box(component: Component) -> BoxFit:
    """Minimum-area rectangle of ``component``'s pixel centres, grown by half a pixel on every side.

    The yaw is the direction of the long side, in ``[0, pi)``.
    """
    pts = component.points_m
    grow = component.pixel_size_m
    hull_pts = pts
    if len(pts) >= 3:
        try:
            hull_pts = pts[ConvexHull(pts).vertices]
        except QhullError:  # collinear pixels (a one-pixel-wide line)
            hull_pts = pts
    best: tuple[float, float, float, float, float, float] | None = None
    edges = np.diff(np.vstack([hull_pts, hull_pts[:1]]), axis=0)
    angles = np.unique(np.mod(np.arctan2(edges[:, 1], edges[:, 0]), np.pi / 2))
    if angles.size == 0:
        angles = np.array([0.0])
    for angle in angles:
        c, s = math.cos(angle), math.sin(angle)
        a = hull_pts @ np.array([c, s])
        b = hull_pts @ np.array([-s, c])
        area = (a.max() - a.min()) * (b.max() - b.min())
        if best is None or area < best[0]:
            best = (area, angle, a.min(), a.max(), b.min(), b.max())
    _, angle, a0, a1, b0, b1 = best
    c, s = math.cos(angle), math.sin(angle)
    ca, cb = (a0 + a1) / 2, (b0 + b1) / 2
    cx, cy = ca * c - cb * s, ca * s + cb * c
    la, lb = a1 - a0 + grow, b1 - b0 + grow
    if lb > la:
        la, lb, angle = lb, la, angle + np.pi / 2
    return BoxFit(float(cx), float(cy), float(la), float(lb), float(np.mod(angle, np.pi)))


@dataclass(frozen=True)
class GateFit:
    """A gate: centre, opening between the posts, post radius, yaw (posts along the local y axis)."""

    x_m: float
    y_m: float
    opening_m: float
    post_radius_m: float
    yaw_rad: float


def fit_gate(component: Component, min_opening_m: float = 0.05) -> GateFit:
    """A gate from its component (two posts joined by the top bar): the box fit's long side holds the posts.

    The post radius is half the box's width (the bar is thinner than the posts); the opening is the long side
    less two post diameters (at least ``min_opening_m``).
    """
    box = fit_box(component)
    post_r = box.width_m / 2
    opening = max(box.length_m - 4 * post_r, min_opening_m)
    return GateFit(box.x_m, box.y_m, opening, post_r, float(np.mod(box.yaw_rad - np.pi / 2, np.pi)))


def camera_centre_m(camera) -> tuple[float, float, float] | None:
    """The camera's centre ``(x, y, z)`` in the arena frame, m (None: an orthographic view, or a pinhole mapping
    pixels to a plane above the floor)."""
    if isinstance(camera, PinholeCeilingCamera):
        if camera.plane_z_m != 0.0:
            return None
        return float(camera.centre_m[0]), float(camera.centre_m[1]), float(camera.height_m)
    position = getattr(camera, "position_m", None)
    return None if position is None else tuple(float(v) for v in position)


def upright_base(component: Component, labels: np.ndarray, camera, height_m: float) -> Component:
    """The part of ``component`` that is the base of an upright object ``height_m`` tall, not its lean.

    A camera above the floor sees an upright object's top displaced away from its nadir (the floor point
    below the camera): the top of the floor point ``p`` appears on the floor plane at
    ``nadir + (p - nadir) * z / (z - height_m)`` (``z``: the camera's height), so the silhouette is the base
    smeared outward. A pixel of the base has its top inside the silhouette too; a pixel of the smeared part
    does not. The component is returned unchanged by a camera without a position (an orthographic top view
    has no lean), when the object would reach the camera, or when under a tenth of its pixels would remain.

    Args:
        component: a component of :func:`segment_obstacles`.
        labels: (H, W) the segmentation's labels.
        camera: the camera of the image (``position_m``, ``metres_to_pixels``).
        height_m: the height taken for the object (a class's typical height, or less to be cautious), m.
    """
    position = camera_centre_m(camera)
    if position is None or height_m <= 0 or len(component.points_m) < 10:
        return component
    cx, cy, cz = position
    if cz <= 1.05 * height_m:
        return component
    nadir = np.array([cx, cy])
    tops_px = camera.metres_to_pixels(nadir + (component.points_m - nadir) * (cz / (cz - height_m)))
    h, w = labels.shape
    ok = np.isfinite(tops_px).all(axis=1)
    uv = np.rint(np.where(ok[:, None], tops_px, 0.0)).astype(int)
    ok &= (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    keep = ok.copy()
    keep[ok] = labels[uv[ok, 1], uv[ok, 0]] == component.label
    if np.count_nonzero(keep) < 0.1 * len(keep):
        return component
    return component.subset(keep)


def compact_parts(component: Component, tile_m: float, min_fill: float = 0.5) -> list[Component]:
    """``component`` as parts whose boxes hug it: itself when its box fit is at least ``min_fill`` full or
    it is no larger than a tile, else its pixels cut by a ``tile_m`` grid on the floor (one part per tile).

    A sprawling component (walls meeting at corners, a border strip, an L of furniture) fitted as one box
    would claim all the floor between its arms; the tiles' boxes cover every pixel of it and little else.
    """
    box = fit_box(component)
    if box.length_m <= tile_m or component.area_m2 >= min_fill * box.length_m * box.width_m:
        return [component]
    cells = np.floor(component.points_m / tile_m).astype(np.int64)
    _, owner = np.unique(cells, axis=0, return_inverse=True)
    owner = owner.ravel()
    return [component.subset(owner == k) for k in range(int(owner.max()) + 1)]


def split_component(component: Component, centres_m: np.ndarray) -> list[Component]:
    """Cut ``component`` among several detections: each pixel goes to the nearest centre (K, 2)."""
    d = np.linalg.norm(component.points_m[:, None, :] - np.asarray(centres_m)[None, :, :], axis=2)
    owner = np.argmin(d, axis=1)
    return [component.subset(owner == k) for k in range(len(centres_m))]


def footprint_iou(a_sd, b_sd, points_m: np.ndarray, cell_area_m2: float) -> float:
    """Intersection over union of two footprints sampled on ``points_m`` (N, 2).

    Args:
        a_sd, b_sd: callables ``points (N, 2) -> signed distance (N,)`` (negative inside).
        points_m: sample points covering both footprints.
        cell_area_m2: area each sample stands for.
    """
    ia, ib = a_sd(points_m) <= 0, b_sd(points_m) <= 0
    union = np.count_nonzero(ia | ib) * cell_area_m2
    return float(np.count_nonzero(ia & ib) * cell_area_m2 / union) if union > 0 else 0.0
