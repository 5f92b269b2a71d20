"""Obstacle footprints from the image: free-space segmentation, connected components, disc and box fits.

Every pixel whose floor point lies inside the arena is compared with a floor colour model fitted to the image
itself: the floor is the bulk of the arena's pixels, so its colour is estimated robustly (median, then a
per-channel plane ``a + b u + c v`` over the pixels near that median, refitted once) and absorbs the global
lighting, colour cast and brightness gradient a real camera adds. A pixel is *not floor* when it is darker than
``darker_ratio`` times the local floor brightness (a soft shadow darkens by at most about a quarter, so it stays
floor), brighter than ``brighter_ratio`` times it, or off the floor's chromaticity by more than
``chroma_distance``. The mask is opened (speckles of noise removed), its holes filled, and cut into 8-connected
components; components smaller than ``min_area_m2`` are dropped. A strip of ``border_margin_m`` along the arena
edge is ignored, and components lying wholly within ``edge_band_m`` of the edge are dropped, so a camera that
sees slightly past the edge (a tilt) does not turn the dark off-arena floor into obstacles.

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
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.spatial import ConvexHull, QhullError

from impedance_diffusion.errors import ConfigError, short_repr
from impedance_diffusion.semantics.change_mask import ChangeMaskConfig, change_mask
from impedance_diffusion.world.scenario import Arena

#: Where perception takes footprints from without a background (``PerceptionConfig.footprints``): the footprint
#: segmenter's map (:func:`segment_footprint_map`) or the floor colour model (:func:`segment_obstacles`).
FOOTPRINT_SOURCES = ("learned", "floor-colour")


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
        footprint_threshold: a pixel of a learned footprint map is not floor from this probability on
            (:func:`segment_footprint_map`).
        footprint_closing_px: the learned mask is closed over this many pixels (a fragment the segmenter
            leaves beside a footprint joins it; :func:`segment_footprint_map`).
        change: the comparison with an empty-arena background, when one is given.
    """

    darker_ratio: float = 0.70
    brighter_ratio: float = 1.25
    chroma_distance: float = 0.045
    min_area_m2: float = 0.002
    border_margin_m: float = 0.05
    edge_band_m: float = 0.15
    opening_px: int = 3
    max_fit_pixels: int = 200_000
    footprint_threshold: float = 0.5
    footprint_closing_px: int = 2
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
            "footprint_threshold": 0.0 < self.footprint_threshold < 1.0,
            "footprint_closing_px": isinstance(self.footprint_closing_px, int)
            and 0 <= self.footprint_closing_px <= 8,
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
    """

    label: int
    pixels_uv: np.ndarray
    points_m: np.ndarray
    pixel_area_m2: np.ndarray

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
        return Component(self.label, self.pixels_uv[keep], self.points_m[keep], self.pixel_area_m2[keep])


@dataclass(frozen=True)
class Segmentation:
    """Result of :func:`segment_obstacles`.

    Attributes:
        mask: (H, W) bool, not floor (after opening and hole filling), inside the segmented arena.
        labels: (H, W) int, 0 = floor or ignored, k = component k.
        components: the kept components (area >= ``min_area_m2``), by label.
        floor_rgb: (H, W, 3) float, the floor colour model (the background itself when one was given).
        arena_mask: (H, W) bool, pixels whose floor point lies in the arena shrunk by the border margin.
    """

    mask: np.ndarray
    labels: np.ndarray
    components: tuple[Component, ...]
    floor_rgb: np.ndarray
    arena_mask: np.ndarray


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


def _in_edge_band(points_m: np.ndarray, arena: Arena, band_m: float) -> bool:
    """Whether every point (N, 2) lies within ``band_m`` of the arena's edge."""
    if band_m <= 0:
        return False
    edge = np.minimum.reduce(
        [points_m[:, 0], arena.width_m - points_m[:, 0], points_m[:, 1], arena.height_m - points_m[:, 1]]
    )
    return bool((edge < band_m).all())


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
    rgb = image.reshape(-1, 3).astype(float)
    floor_rgb = np.zeros((h * w, 3))
    mask = np.zeros(h * w, dtype=bool)
    if background is not None:
        mask2d = change_mask(image, background, inside.reshape(h, w), config.change)
        floor_rgb = background.reshape(-1, 3).astype(float)
    elif np.count_nonzero(inside) >= 10:
        model = _fit_floor(rgb[inside], uv[inside], config)
        design = np.column_stack([np.ones(int(inside.sum())), uv[inside]])
        floor_in = design @ model
        floor_rgb[inside] = floor_in
        ratio = rgb[inside].mean(axis=1) / np.maximum(floor_in.mean(axis=1), 1.0)
        mask[inside] = (
            (ratio < config.darker_ratio)
            | (ratio > config.brighter_ratio)
            | (_chroma_gap(rgb[inside], floor_in) > config.chroma_distance)
        )
    if background is None:
        mask2d = mask.reshape(h, w)
        if config.opening_px > 1:
            mask2d = ndimage.binary_opening(mask2d, structure=np.ones((config.opening_px, config.opening_px)))
        mask2d = ndimage.binary_fill_holes(mask2d) & inside.reshape(h, w)
    labels, components = _components(mask2d, uv, floor_m, camera, arena, config)
    return Segmentation(mask2d, labels, components, floor_rgb.reshape(h, w, 3), inside.reshape(h, w))


def _components(
    mask2d: np.ndarray, uv: np.ndarray, floor_m: np.ndarray, camera, arena: Arena, config: SegmentationConfig
) -> tuple[np.ndarray, tuple[Component, ...]]:
    """The 8-connected components of ``mask2d`` (H, W) large enough and not in the edge band, and their labels.

    Args:
        uv, floor_m: (H W, 2) every pixel centre and its floor point (metres), row-major.
    """
    h, w = mask2d.shape
    labels, count = ndimage.label(mask2d, structure=np.ones((3, 3), dtype=int))
    components = []
    if count:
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
            components.append(Component(k, uv[idx], floor_m[idx], areas))
        labels = flat.reshape(h, w)
    return labels, tuple(components)


def segment_footprint_map(
    occupied: np.ndarray, view_camera, arena: Arena, config: SegmentationConfig | None = None
) -> Segmentation:
    """Components of a learned footprint map (:class:`~impedance_diffusion.perception.footprint_model.FootprintMap`).

    Args:
        occupied: (S, S) probability that something stands on each pixel of the arena's top view.
        view_camera: the top view's camera (an orthographic view: its components show no lean).
        arena: the floor; pixels outside it (less the border margin) are ignored.
        config: ``footprint_threshold``, the area floor and the edge band (the colour thresholds are unused).

    Returns:
        The segmentation in the top view's pixels (``floor_rgb`` is zero: there is no colour model).
    """
    config = config or SegmentationConfig()
    h, w = occupied.shape
    v, u = np.mgrid[0:h, 0:w]
    uv = np.stack([u.ravel(), v.ravel()], axis=1).astype(float)
    floor_m = view_camera.pixels_to_metres(uv)
    inside = arena.contains(floor_m, margin_m=config.border_margin_m).reshape(h, w)
    mask2d = occupied >= config.footprint_threshold
    pad = config.footprint_closing_px
    if pad:  # padded first: a closing erodes what touches the image border
        closed = ndimage.binary_closing(np.pad(mask2d, pad), np.ones((3, 3), dtype=bool), iterations=pad)
        mask2d = closed[pad:-pad, pad:-pad]
    mask2d = ndimage.binary_fill_holes(mask2d) & inside
    labels, components = _components(mask2d, uv, floor_m, view_camera, arena, config)
    return Segmentation(mask2d, labels, components, np.zeros((h, w, 3)), inside)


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
