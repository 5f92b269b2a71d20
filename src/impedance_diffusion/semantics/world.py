"""The perceived world: every obstacle the image shows, with its class, footprint, height and parameters.

:func:`perceive_world` is what the controller flies on when it must not read a scenario's ground truth:

1. the reader (the embedded detector or a VLM) reads an orthographic top view of the arena resampled from the
   camera's image, so any camera works with a reader trained on top views; its objects carry a class (or a
   phrase) and a centre;
2. retrieval turns each object's class or phrase into impedance parameters (ignored phrases are dropped);
3. the footprints: by default (``footprints="learned"``) the footprint segmenter
   (:mod:`~impedance_diffusion.perception.footprint_model`) marks the floor cells of the arena's top view
   that an object's *base* stands on, cut into components by
   :func:`~impedance_diffusion.semantics.footprints.segment_footprint_map` (floor texture, glare and the
   lean of tall objects are floor); given the same camera's view of the empty arena (``background``), the
   not-floor pixels are those of the camera's own image that differ from it (the change mask of
   :mod:`~impedance_diffusion.semantics.change_mask`: every footprint is supported by change); with
   ``footprints="floor-colour"`` and no background,
   :func:`~impedance_diffusion.semantics.footprints.segment_obstacles` compares the camera's image with a
   floor colour model fitted to it;
4. each detection is matched to the component under (or within ``match_distance_m`` of) its centre; a
   component with several detections is split among those within ``match_distance_m`` of it (when none is,
   the nearest takes it whole: detections that reach it only through their class's radius would cut it into
   slivers); the footprint is fitted by class (a disc for cylinders and humans, a gate's posts for gates, an
   oriented box otherwise) and the centre is the fit's;
5. a detected gate's posts (two blobs: its bar is above the floor) are joined into one component (two gate
   detections within half the narrowest opening of each other are one gate read twice); a
   component no detection explains takes the class the footprint segmenter gives it when that class is
   named and clear (``segmenter_class_share``), else it becomes an ``unknown`` obstacle with its box
   footprint and the conservative parameter set, and so does a detection whose fitted footprint does not
   fit its class's physical size range (:mod:`~impedance_diffusion.semantics.class_size`: a 1.0 x 0.7 m
   dark crate the detector calls a trolley is wider than any trolley), allowing for the fit's error and
   for how far the camera sees the class's top lean outward (for a learned footprint, which is meant to be
   the base, the lean of ``learned_lean_height_m``: the segmenter still marks the lowest part); a
   detection with no component under it is dropped (nothing is on the floor there) and listed in
   :attr:`PerceivedWorld.dropped`, but for a confident pole with learned footprints, which keeps the class's
   default size (``unseen_pole_min_confidence``: the segmenter misses thin bases);
6. with learned footprints the segmenter's class of a detection's footprint also counts: it replaces the
   detector's class, before the size check, when it is another named class and clear
   (``segmenter_override_share``);
7. last, before the size check, the crop classifier looks again at every footprint through a floor window
   centred on it, resampled from the camera's image (:mod:`~impedance_diffusion.perception.crop_classifier`);
   its class, ``unknown`` included, is the footprint's when it is clear (``crop_class_min_prob``), and two
   looks that agree allow a larger footprint (``crop_confirmed_margin_m``); gates neither give nor take a
   class this way (their footprint is two joined posts).

Heights are the class's typical height (``DEFAULT_SIZES_M``); an unknown obstacle's height is not known and
takes the ``unknown`` default (2 m, i.e. assumed to reach the flight altitude).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from scipy import ndimage

from impedance_diffusion.errors import ConfigError, InputError, short_repr
from impedance_diffusion.perception.base import DetectedObject, SceneDescription, SceneReader, check_image
from impedance_diffusion.retrieval.parameters import UNKNOWN_CLASS, ImpedanceParameters, ParameterTable
from impedance_diffusion.retrieval.retriever import PhraseResolution
from impedance_diffusion.semantics.association import ObstacleAssignment, PerceivedParameters
from impedance_diffusion.semantics.change_mask import check_background
from impedance_diffusion.semantics.class_size import DISC_KINDS, fits_class_size
from impedance_diffusion.semantics.footprints import (
    FOOTPRINT_SOURCES,
    Component,
    Segmentation,
    SegmentationConfig,
    fit_box,
    fit_disc,
    fit_gate,
    segment_footprint_map,
    segment_obstacles,
    split_component,
)
from impedance_diffusion.semantics.gate_posts import find_gate_posts
from impedance_diffusion.world.camera import OrthoTopCamera
from impedance_diffusion.world.class_sizes import GATE_OPENING_M, largest_footprint_m
from impedance_diffusion.world.geometry import union_signed_distance_m
from impedance_diffusion.world.rectify import rectify_to_topview, topview_camera
from impedance_diffusion.world.scenario import (
    DEFAULT_SIZES_M,
    OBSTACLE_KINDS,
    Arena,
    Obstacle,
    Scenario,
    SwarmSettings,
)

if TYPE_CHECKING:  # the networks' modules import torch: loaded only when they are used
    from impedance_diffusion.perception.crop_classifier import CropClassifier
    from impedance_diffusion.perception.footprint_model import FootprintMap, FootprintSegmenter

#: Classes whose footprint is an oriented box (``length_m`` along ``yaw_rad``, ``width_m`` across).
BOX_KINDS = frozenset({"chair", "trolley", "wall", UNKNOWN_CLASS})
#: A footprint wholly within this distance of a found gate post's centre, or a pole detection that close, is
#: that post, metres (the largest post radius, 0.07 m, and the segmenter's spill and lean).
GATE_POST_REACH_M = 0.15
#: A pole detection under this confidence may be one of a gate's posts read as a pole.
POST_AS_POLE_MAX_CONFIDENCE = 0.6


class Resolver(Protocol):
    """What :func:`perceive_world` needs of retrieval (a ``Retriever`` or a :class:`ClassNameResolver`)."""

    table: ParameterTable

    def resolve_labelled(
        self, phrases: Sequence[str], class_names: Sequence[str | None]
    ) -> list[PhraseResolution]: ...


class ClassNameResolver:
    """Retrieval without a text model: a known class name is used as is, anything else is ``unknown``.

    Enough for a closed-set detector (the embedded reader names database classes); an open-vocabulary reader
    needs the real ``Retriever``.
    """

    def __init__(self, table: ParameterTable) -> None:
        self.table = table

    def resolve_labelled(
        self, phrases: Sequence[str], class_names: Sequence[str | None]
    ) -> list[PhraseResolution]:
        out = []
        for phrase, name in zip(phrases, class_names, strict=True):
            for candidate in (name, phrase):
                if candidate and self.table.is_known(candidate):
                    key = candidate.strip().lower()
                    out.append(PhraseResolution(phrase, key, 1.0, key, self.table.for_class(key)))
                    break
            else:
                out.append(PhraseResolution(phrase, UNKNOWN_CLASS, 0.0, "", self.table.conservative))
        return out


@dataclass(frozen=True)
class PerceptionConfig:
    """Settings of :func:`perceive_world`.

    Attributes:
        segmentation: floor / not-floor thresholds.
        reader_image_px: side of the square top view of the arena given to the reader, pixels.
        supersample: each reader pixel averages ``supersample^2`` samples of the camera image.
        match_distance_m: a detection whose centre misses every component is matched to the nearest one
            within this distance (or within its class's default bounding radius, if larger).
        duplicate_distance_m: two detections of the same class in one component closer than this are one
            obstacle (the more confident one is kept).
        min_size_fraction: a detected obstacle whose fitted footprint has a bounding radius below this fraction
            of its class's default is only partly segmented (an object hardly darker than the floor): it gets
            the class's default size, centred on the detection.
        class_size_margin_m: how much longer or wider than its class's largest footprint (and its lean) a
            detection's footprint may be before it is called ``unknown`` (the fit's error), metres
            (:func:`~impedance_diffusion.semantics.class_size.fits_class_size`).
        footprints: where footprints come from without a background: ``"learned"`` (the footprint
            segmenter on the arena's top view) or ``"floor-colour"`` (the floor colour model on the
            camera's image).
        segmenter_class_share: a learned footprint no detection explains takes the segmenter's class when
            that class is named and holds at least this share of the footprint's obstacle probability
            (above 1: never; it is then ``unknown``).
        segmenter_override_share: a detection's class gives way to the segmenter's for its learned footprint
            when the segmenter's class is another named one holding at least this share of the footprint's
            obstacle probability (above 1: never; ``docs/benchmarks.md`` has what each share gave).
        learned_margin_m: every footprint fitted to the learned map but a person's (whom the controller
            keeps a clearance from) is grown by this much on every side after the class-size check, metres
            (the segmenter's boundary falls up to a top-view pixel inside the base: 0.027 m at 3.5 m / 128 px;
            ``docs/benchmarks.md`` has what growing a person's gave).
        unseen_pole_min_confidence: with learned footprints, a cylinder detection with no footprint within its
            reach is still an obstacle, of the class's default size at the detection's centre, when its
            confidence is at least this (above 1: never; it is dropped like other unsupported detections). The
            segmenter misses thin bases (a pole is 1-2 px of the 128 px view); a missed pole is flown into.
            Other classes are not kept so: a gate stands on the posts searched for on the map
            (``gate_post_min_confidence``), and the segmenter does not miss a person's or a chair's base for
            its size (kept, a person's second reading became a second person).
        unseen_crop_min_confidence: a less confident such pole detection is kept the same way when its
            confidence is at least this and the crop classifier, on the floor window centred on the detection,
            calls it a pole with at least ``crop_class_min_prob`` (two looks agree that a pole the segmenter
            missed stands there).
        gate_post_min_confidence: with learned footprints, a gate detection at least this confident whose
            floor window the crop classifier calls a gate (at least ``crop_class_min_prob``) stands on the two
            posts :func:`~impedance_diffusion.semantics.gate_posts.find_gate_posts` finds on the map around it,
            whether or not they passed the segmenter's threshold; the footprints and the pole detections on
            those posts are the gate's (above 1: never).
        learned_lean_height_m: the class-size check of a learned footprint allows the lean of this height
            (at most the class's typical one; none for poles), seen from the camera that took the image: the
            segmenter still marks the lowest part of what stands on a base (a chair's seat, a person's legs),
            metres (:func:`~impedance_diffusion.semantics.class_size.fits_class_size`; ``docs/benchmarks.md``
            has the heights measured).
        crop_class_min_prob: every footprint's class is the crop classifier's
            (:mod:`~impedance_diffusion.perception.crop_classifier`: a floor window centred on it, resampled
            from the camera's image) when the classifier gives that class at least this probability, before
            the class-size check; ``unknown`` too, gates neither (above 1: never, and the classifier is not
            loaded).
        crop_confirmed_margin_m: a footprint whose class the crop classifier gives too may be this much
            larger than the class-size check allows otherwise, metres (two looks agree: what is left is the
            segmenter's spill; a desk the detector calls a chair is still far too large).
    """

    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)
    reader_image_px: int = 128
    supersample: int = 4
    match_distance_m: float = 0.15
    duplicate_distance_m: float = 0.20
    min_size_fraction: float = 0.6
    class_size_margin_m: float = 0.05
    footprints: str = "learned"
    segmenter_class_share: float = 0.6
    segmenter_override_share: float = 0.8
    learned_margin_m: float = 0.02
    unseen_pole_min_confidence: float = 0.5
    unseen_crop_min_confidence: float = 0.4
    gate_post_min_confidence: float = 0.4
    learned_lean_height_m: float = 0.5
    crop_class_min_prob: float = 0.6
    crop_confirmed_margin_m: float = 0.10

    def __post_init__(self) -> None:
        if self.footprints not in FOOTPRINT_SOURCES:
            raise ConfigError(
                f"PerceptionConfig: field 'footprints' = {short_repr(self.footprints)}: "
                f"must be one of {list(FOOTPRINT_SOURCES)}"
            )
        if not isinstance(self.segmentation, SegmentationConfig):
            raise ConfigError(
                f"PerceptionConfig: field 'segmentation' = {short_repr(self.segmentation)}: "
                "must be a SegmentationConfig"
            )
        for name, low, high in (("reader_image_px", 8, 4096), ("supersample", 1, 8)):
            value = getattr(self, name)
            if not isinstance(value, int) or not low <= value <= high:
                raise ConfigError(
                    f"PerceptionConfig: field '{name}' = {short_repr(value)}: must be an integer in [{low}, {high}]"
                )
        for name in (
            "match_distance_m",
            "duplicate_distance_m",
            "min_size_fraction",
            "class_size_margin_m",
            "segmenter_class_share",
            "segmenter_override_share",
            "learned_margin_m",
            "unseen_pole_min_confidence",
            "unseen_crop_min_confidence",
            "gate_post_min_confidence",
            "learned_lean_height_m",
            "crop_class_min_prob",
            "crop_confirmed_margin_m",
        ):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and 0 <= value <= 10):
                raise ConfigError(
                    f"PerceptionConfig: field '{name}' = {short_repr(value)}: must be in [0, 10]"
                )


@dataclass(frozen=True)
class PerceivedObstacle:
    """Everything perceived about one obstacle.

    Attributes:
        obstacle: the obstacle as the controller and a scenario file see it (class, centre, footprint sizes,
            height).
        class_name: the retrieved class (may be a database class that is no scenario kind; then the obstacle's
            ``kind`` is ``unknown`` and its parameters are still the class's).
        confidence: the reader's confidence in the class, [0, 1]; 0 for an unknown obstacle.
        height_known: whether ``obstacle.height_m`` is the class's typical height (False: the unknown default).
        params: its impedance parameters.
        area_m2: floor area of its image component, m^2.
        detection_index: index of its object in :attr:`PerceivedWorld.scene`, None for unknown obstacles.
    """

    obstacle: Obstacle
    class_name: str
    confidence: float
    height_known: bool
    params: ImpedanceParameters
    area_m2: float
    detection_index: int | None

    def to_dict(self) -> dict[str, Any]:
        o = self.obstacle
        out: dict[str, Any] = {
            "name": o.name,
            "class": self.class_name,
            "kind": o.kind,
            "x_m": round(o.x_m, 4),
            "y_m": round(o.y_m, 4),
            "yaw_rad": round(o.yaw_rad, 4),
            "bounding_radius_m": round(o.bounding_radius_m(), 4),
            "height_m": o.height_m if self.height_known else None,
            "confidence": round(self.confidence, 4),
            "area_m2": round(self.area_m2, 5),
        }
        if o.kind in DISC_KINDS:
            out["radius_m"] = round(o.radius_m, 4)
        elif o.kind == "gate":
            out.update(opening_m=round(o.opening_m, 4), post_radius_m=round(o.post_radius_m, 4))
        else:
            out.update(length_m=round(o.length_m, 4), width_m=round(o.width_m, 4))
        return out


@dataclass(frozen=True)
class PerceivedWorld:
    """The world as perception sees it: the controller's obstacles and their parameters.

    Attributes:
        items: one :class:`PerceivedObstacle` per obstacle, named ``{class}_{k}`` (``unknown_{k}``).
        scene: the reader's output (centres in the reader's top-view pixels and in metres).
        resolutions: the retrieval decision of each scene object.
        parameters: the parameter source keyed by the perceived obstacle names (``ParameterSource``).
        dropped: indices of scene objects that no image component supports (or that retrieval ignored).
    """

    items: tuple[PerceivedObstacle, ...]
    scene: SceneDescription
    resolutions: tuple[PhraseResolution, ...]
    parameters: PerceivedParameters
    dropped: tuple[int, ...] = ()

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        """The perceived obstacles (``world.scenario.Obstacle``), in :attr:`items` order."""
        return tuple(item.obstacle for item in self.items)

    @property
    def confidences(self) -> tuple[float, ...]:
        """Class confidence of each obstacle, in :attr:`items` order (0 for unknown obstacles)."""
        return tuple(item.confidence for item in self.items)

    def to_dict(self) -> dict[str, Any]:
        """JSON form: ``obstacles`` (class, centre, footprint, height, confidence) and ``parameters`` per class."""
        classes = sorted({item.class_name for item in self.items})
        return {
            "reader": self.scene.reader,
            "free_text": self.scene.free_text,
            "obstacles": [item.to_dict() for item in self.items],
            "parameters": {name: self.parameters.for_class(name).to_dict() for name in classes},
            "dropped_detections": [
                {
                    "class": self.resolutions[i].class_name,
                    "x_m": self.scene.objects[i].x_m,
                    "y_m": self.scene.objects[i].y_m,
                    "confidence": self.scene.objects[i].confidence,
                }
                for i in self.dropped
            ],
        }

    def to_scenario(
        self,
        arena: Arena,
        start_m: tuple[float, float],
        goal_m: tuple[float, float],
        swarm: SwarmSettings | None = None,
        name: str = "perceived",
        description: str = "",
    ) -> Scenario:
        """A scenario holding the perceived obstacles (footprints clipped into the arena where they cross it)."""
        obstacles = tuple(clip_into_arena(o, arena) for o in self.obstacles)
        return Scenario(
            name,
            arena,
            obstacles,
            (float(start_m[0]), float(start_m[1])),
            (float(goal_m[0]), float(goal_m[1])),
            swarm if swarm is not None else SwarmSettings(),
            description or f"perceived by {self.scene.reader}: {self.scene.free_text}",
        )


def clip_into_arena(obstacle: Obstacle, arena: Arena) -> Obstacle:
    """``obstacle`` with its footprint inside ``arena``.

    A footprint that crosses the edge a little is moved in; a box footprint larger than the arena (clutter
    the camera sees beyond it) becomes the axis-aligned box of its bounds cut to the arena, which covers all
    of it that lies inside.
    """
    lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
    for prim in obstacle.footprint(0.0):
        corners = _primitive_bounds(prim)
        lo, hi = np.minimum(lo, corners[0]), np.maximum(hi, corners[1])
    size = np.array([arena.width_m, arena.height_m])
    if obstacle.kind in BOX_KINDS and np.any(hi - lo > size):
        lo, hi = np.clip(lo, 0.0, size), np.clip(hi, 0.0, size)
        centre, extent = (lo + hi) / 2, np.maximum(hi - lo, 1e-3)
        return replace(
            obstacle,
            x_m=float(centre[0]),
            y_m=float(centre[1]),
            yaw_rad=0.0,
            length_m=float(extent[0]),
            width_m=float(extent[1]),
        )
    shift = np.maximum(-lo, 0.0) - np.maximum(hi - size, 0.0)
    if not shift.any():
        return obstacle
    return replace(obstacle, x_m=obstacle.x_m + float(shift[0]), y_m=obstacle.y_m + float(shift[1]))


def _primitive_bounds(prim) -> np.ndarray:
    if hasattr(prim, "radius_m"):
        r = prim.radius_m
        return np.array([[prim.cx_m - r, prim.cy_m - r], [prim.cx_m + r, prim.cy_m + r]])
    c, s = abs(math.cos(prim.yaw_rad)), abs(math.sin(prim.yaw_rad))
    ex = c * prim.half_length_m + s * prim.half_width_m
    ey = s * prim.half_length_m + c * prim.half_width_m
    return np.array([[prim.cx_m - ex, prim.cy_m - ey], [prim.cx_m + ex, prim.cy_m + ey]])


def arena_top_view(image: np.ndarray, camera, arena: Arena, size_px: int, supersample: int = 4) -> np.ndarray:
    """The arena as an orthographic (size_px, size_px, 3) uint8 top view resampled from ``camera``'s image.

    Each output pixel averages ``supersample^2`` bilinear samples; floor points the camera does not see are
    filled with the nearest seen pixel.
    """
    n = size_px * supersample
    ortho = OrthoTopCamera(arena.width_m, arena.height_m, n, n)
    v, u = np.mgrid[0:n, 0:n]
    metres = ortho.pixels_to_metres(np.stack([u.ravel(), v.ravel()], axis=1).astype(float))
    src = camera.metres_to_pixels(metres)
    src = np.where(np.isfinite(src), src, -1.0)
    out = np.empty((n * n, 3))
    for ch in range(3):
        out[:, ch] = ndimage.map_coordinates(
            image[:, :, ch].astype(float), [src[:, 1], src[:, 0]], order=1, mode="nearest"
        )
    out = out.reshape(size_px, supersample, size_px, supersample, 3).mean(axis=(1, 3))
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def _make_obstacle(name: str, kind: str, component: Component) -> Obstacle:
    height = DEFAULT_SIZES_M[kind]["height_m"]
    if kind in DISC_KINDS:
        d = fit_disc(component)
        return Obstacle(name, kind, d.x_m, d.y_m, radius_m=d.radius_m, height_m=height)
    if kind == "gate":
        g = fit_gate(component)
        return Obstacle(
            name,
            kind,
            g.x_m,
            g.y_m,
            yaw_rad=g.yaw_rad,
            opening_m=g.opening_m,
            post_radius_m=g.post_radius_m,
            height_m=height,
        )
    b = fit_box(component)
    return Obstacle(
        name, kind, b.x_m, b.y_m, yaw_rad=b.yaw_rad, length_m=b.length_m, width_m=b.width_m, height_m=height
    )


def _grown(obstacle: Obstacle, margin_m: float) -> Obstacle:
    """``obstacle`` with its footprint grown by ``margin_m`` on every side (a gate's posts stay where they are)."""
    if margin_m <= 0:
        return obstacle
    if obstacle.kind == "gate":
        return replace(
            obstacle,
            post_radius_m=obstacle.post_radius_m + margin_m,
            opening_m=max(obstacle.opening_m - 2 * margin_m, 0.01),
        )
    if obstacle.kind in DISC_KINDS:
        return replace(obstacle, radius_m=obstacle.radius_m + margin_m)
    return replace(
        obstacle, length_m=obstacle.length_m + 2 * margin_m, width_m=obstacle.width_m + 2 * margin_m
    )


def _class_radius_m(class_name: str) -> float:
    """Bounding radius of a class's default size (0 for classes that are no scenario kind)."""
    if class_name not in DEFAULT_SIZES_M:
        return 0.0
    return Obstacle("default", class_name, 0.0, 0.0, **DEFAULT_SIZES_M[class_name]).bounding_radius_m()


def _too_small(obstacle: Obstacle, config: PerceptionConfig) -> bool:
    """Whether a fitted footprint is far smaller than its class's default (``min_size_fraction``)."""
    return obstacle.bounding_radius_m() < config.min_size_fraction * _class_radius_m(obstacle.kind)


def _gate_on_posts(
    name: str,
    obj: DetectedObject,
    footprint_map: FootprintMap,
    components: Sequence[Component],
    others_m: Sequence[np.ndarray],
    arena: Arena,
    config: PerceptionConfig,
) -> Obstacle:
    """The gate detected at ``obj`` standing on the two posts :func:`find_gate_posts` finds on the map, where
    no other detection among ``others_m`` claims a footprint (:func:`_where_posts_may_be`)."""
    occupied = _where_posts_may_be(footprint_map, components, others_m, arena, config.match_distance_m)
    camera = topview_camera((arena.width_m, arena.height_m), occupied.shape[-1])
    posts = find_gate_posts(occupied, camera.metres_to_pixels, (obj.x_m, obj.y_m))
    return Obstacle(
        name,
        "gate",
        posts.x_m,
        posts.y_m,
        yaw_rad=posts.yaw_rad,
        opening_m=posts.opening_m,
        post_radius_m=posts.post_radius_m,
        height_m=DEFAULT_SIZES_M["gate"]["height_m"],
    )


def _at_least_class_size(obstacle: Obstacle, obj: DetectedObject, fraction: float) -> Obstacle:
    """``obstacle``, or its class's default size at the detection's centre when the fit is far smaller."""
    if obstacle.bounding_radius_m() >= fraction * _class_radius_m(obstacle.kind):
        return obstacle
    sizes = {k: max(getattr(obstacle, k), v) for k, v in DEFAULT_SIZES_M[obstacle.kind].items()}
    return replace(obstacle, x_m=float(obj.x_m), y_m=float(obj.y_m), **sizes)


def _component_distance_m(component: Component, point_m: np.ndarray) -> float:
    return float(np.min(np.linalg.norm(component.points_m - point_m, axis=1)))


def perceive_world(
    image: np.ndarray,
    camera,
    reader: SceneReader,
    retriever: Resolver,
    arena: Arena,
    config: PerceptionConfig | None = None,
    background: np.ndarray | None = None,
    segmenter: FootprintSegmenter | None = None,
    classifier: CropClassifier | None = None,
) -> PerceivedWorld:
    """Perceive every obstacle of ``image``: class, centre, footprint, height, confidence and parameters.

    Args:
        image: (H, W, 3) uint8 RGB of the camera (``camera.width_px`` x ``camera.height_px``).
        camera: the camera that took it (``pixels_to_metres`` / ``metres_to_pixels`` on the floor plane).
        reader: the scene reader (it reads a ``config.reader_image_px`` orthographic top view of the arena).
        retriever: a ``Retriever`` (or :class:`ClassNameResolver`) mapping each object to parameters.
        arena: the floor the obstacles stand on.
        config: thresholds (defaults when None).
        background: (H, W, 3) uint8, the same camera's view of the empty arena (same size as ``image``), or
            None: the footprints are then what differs from it (a detection with no change under it is
            dropped; a changed blob no detection explains is an ``unknown`` obstacle).
        segmenter: the footprint segmenter of ``footprints="learned"``; None = the shipped one.
        classifier: the crop classifier of ``config.crop_class_min_prob``; None = the shipped one.

    Returns:
        The perceived world (see the module docstring for how each obstacle is found).

    Raises:
        InputError: an image that is not (H, W, 3) uint8 or whose size is not the camera's, or a background
            of another size.
    """
    config = config or PerceptionConfig()
    check_image(image, "perceive_world")
    if image.shape[:2] != (camera.height_px, camera.width_px):
        raise InputError(
            f"perceive_world: image is {image.shape[1]}x{image.shape[0]} px but the camera is "
            f"{camera.width_px}x{camera.height_px} px"
        )
    if background is not None:
        check_background(background, image)
    size = config.reader_image_px
    view = arena_top_view(image, camera, arena, size, config.supersample)
    view_camera = OrthoTopCamera(arena.width_m, arena.height_m, size, size)
    scene = reader.read(view).with_metric_positions(view_camera.pixels_to_metres)
    resolutions = tuple(
        retriever.resolve_labelled(
            [o.class_text for o in scene.objects], [o.class_name for o in scene.objects]
        )
    )
    segmentation, footprint_map = _segment(image, camera, arena, config, background, segmenter)
    skipped = _gates_read_twice(scene.objects, resolutions) | {
        i for i, r in enumerate(resolutions) if r.ignored
    }
    if config.crop_class_min_prob <= 1.0:
        classifier = classifier or shipped_crop_classifier()
    posted: list[tuple[int, Obstacle]] = []
    on_posts: set[int] = set()
    components = list(segmentation.components)
    if footprint_map is not None and config.gate_post_min_confidence <= 1.0:
        posted, components, on_posts = _gates_on_found_posts(
            image,
            camera,
            arena,
            scene.objects,
            resolutions,
            skipped,
            components,
            footprint_map,
            classifier,
            config,
        )
    on_found_posts = {i for i, _ in posted}
    skipped |= on_found_posts | on_posts
    components, gates = _join_gate_posts(
        components, scene.objects, resolutions, skipped, config.match_distance_m
    )
    owners: dict[int, list[int]] = {}
    dropped: list[int] = []
    unsupported: list[int] = []
    for i, (obj, res) in enumerate(zip(scene.objects, resolutions, strict=True)):
        if i in on_found_posts:
            continue
        if i in skipped or not components:
            dropped.append(i)
            continue
        if i in gates:
            owners.setdefault(gates[i], []).append(i)
            continue
        point = np.array([obj.x_m, obj.y_m])
        dist = [_component_distance_m(c, point) for c in components]
        k = int(np.argmin(dist))
        if dist[k] > max(config.match_distance_m, _class_radius_m(res.class_name)):
            unsupported.append(i)
            continue
        owners.setdefault(k, []).append(i)
    items: list[PerceivedObstacle] = []
    counters: dict[str, int] = {}

    def next_name(kind_class: str) -> str:
        counters[kind_class] = counters.get(kind_class, 0) + 1
        return f"{kind_class}_{counters[kind_class]}"

    def add(
        kind_class: str,
        params: ImpedanceParameters,
        comp: Component,
        obj: DetectedObject | None,
        index: int | None,
        confidence: float = 0.0,
    ) -> None:
        kind = kind_class if kind_class in OBSTACLE_KINDS else UNKNOWN_CLASS

        def relabelled(name: str) -> tuple[str, ImpedanceParameters, str]:
            resolution = retriever.resolve_labelled([name], [name])[0]
            named = resolution.class_name
            return named, resolution.params, named if named in OBSTACLE_KINDS else UNKNOWN_CLASS

        if obj is not None:
            vote = _segmenter_class(footprint_map, comp, config.segmenter_override_share)
            if vote is not None and vote[0] != kind:
                kind_class, params, kind = relabelled(vote[0])
        # a gate's footprint is its two posts; a window on one post alone looks like a pole
        crop = (
            None
            if kind == "gate"
            else _crop_class(classifier, image, camera, comp.centroid_m, config.crop_class_min_prob)
        )
        if crop is not None and crop != UNKNOWN_CLASS and crop != kind:
            kind_class, params, kind = relabelled(crop)
        lean_height_m = None if footprint_map is None else config.learned_lean_height_m
        margin_m = config.class_size_margin_m + (config.crop_confirmed_margin_m if crop == kind else 0.0)
        if crop == UNKNOWN_CLASS or not fits_class_size(kind, comp, camera, margin_m, lean_height_m):
            kind = kind_class = UNKNOWN_CLASS
            params, obj, confidence = retriever.table.conservative, None, 0.0
        obstacle = _make_obstacle(next_name(kind_class), kind, comp)
        if obj is not None and kind == "gate" and footprint_map is not None and _too_small(obstacle, config):
            others = _not_its_posts_m(scene.objects, resolutions, skipped, index)
            obstacle = _gate_on_posts(obstacle.name, obj, footprint_map, components, others, arena, config)
        if obj is not None and kind in OBSTACLE_KINDS and kind != UNKNOWN_CLASS:
            obstacle = _at_least_class_size(obstacle, obj, config.min_size_fraction)
        if footprint_map is not None and kind != "human":  # a person's margin is the people layer's clearance
            obstacle = _grown(obstacle, config.learned_margin_m)
        items.append(
            PerceivedObstacle(
                obstacle,
                kind_class,
                confidence if obj is None else obj.confidence,
                kind != UNKNOWN_CLASS,
                params,
                comp.area_m2,
                index,
            )
        )

    for k, comp in enumerate(components):
        members = owners.get(k, [])
        if k not in gates.values():
            members = _claimants(members, comp, scene.objects, config.match_distance_m, dropped)
        members = _dedupe(members, scene.objects, resolutions, config.duplicate_distance_m, dropped)
        if not members:
            vote = _segmenter_class(footprint_map, comp, config.segmenter_class_share)
            if vote is None:
                add(UNKNOWN_CLASS, retriever.table.conservative, comp, None, None)
            else:
                resolution = retriever.resolve_labelled([vote[0]], [vote[0]])[0]
                add(resolution.class_name, resolution.params, comp, None, None, vote[1])
            continue
        parts = (
            [comp]
            if len(members) == 1
            else split_component(
                comp, np.array([[scene.objects[i].x_m, scene.objects[i].y_m] for i in members])
            )
        )
        for i, part in zip(members, parts, strict=True):
            if part.pixels_uv.shape[0] == 0:
                dropped.append(i)
                continue
            add(resolutions[i].class_name, resolutions[i].params, part, scene.objects[i], i)
    for i, gate in posted:
        name = next_name("gate")
        obstacle = _grown(replace(gate, name=name), config.learned_margin_m)
        items.append(
            PerceivedObstacle(
                obstacle, "gate", scene.objects[i].confidence, True, resolutions[i].params, 0.0, i
            )
        )
    for i in unsupported:
        obj, res = scene.objects[i], resolutions[i]
        if footprint_map is None or not _kept_unseen(obj, res.class_name, config, classifier, image, camera):
            dropped.append(i)
        else:
            name, sizes = next_name(res.class_name), DEFAULT_SIZES_M[res.class_name]
            obstacle = Obstacle(name, res.class_name, obj.x_m, obj.y_m, **sizes)
            items.append(
                PerceivedObstacle(obstacle, res.class_name, obj.confidence, True, res.params, 0.0, i)
            )
    assignments = [
        ObstacleAssignment(item.obstacle.name, item.class_name, item.params, item.detection_index, None)
        for item in items
    ]
    return PerceivedWorld(
        tuple(items),
        scene,
        resolutions,
        PerceivedParameters(assignments, retriever.table),
        tuple(sorted(dropped)),
    )


def _gates_on_found_posts(
    image: np.ndarray,
    camera,
    arena: Arena,
    objects: Sequence[DetectedObject],
    resolutions: Sequence[PhraseResolution],
    skipped: set[int],
    components: list[Component],
    footprint_map: FootprintMap,
    classifier: CropClassifier | None,
    config: PerceptionConfig,
) -> tuple[list[tuple[int, Obstacle]], list[Component], set[int]]:
    """The gates that stand on the posts :func:`find_gate_posts` finds (``gate_post_min_confidence``).

    The posts are not searched for on the footprints of other detections, but for those of doubtful poles
    (confidence under ``POST_AS_POLE_MAX_CONFIDENCE``: a post read as a pole): a confident pole beside a gate
    is a pole, not one of its posts.

    Returns:
        ``(detection index, gate)`` for every such gate detection; ``components`` without those lying wholly
        within ``GATE_POST_REACH_M`` of one of their posts or within the gate's reach (:func:`_within_gate`);
        and the doubtful pole detections within ``GATE_POST_REACH_M`` of a post.
    """
    live = [j for j in range(len(objects)) if j not in skipped]
    points = {j: np.array([objects[j].x_m, objects[j].y_m]) for j in live}
    doubtful_poles = {j for j in live if _maybe_post(objects[j], resolutions[j])}
    posted: list[tuple[int, Obstacle]] = []
    on_posts: set[int] = set()
    for i in live:
        obj = objects[i]
        if resolutions[i].class_name != "gate" or obj.confidence < config.gate_post_min_confidence:
            continue
        crop = _crop_class(classifier, image, camera, points[i], config.crop_class_min_prob, with_gates=True)
        if crop != "gate":
            continue
        others = _not_its_posts_m(objects, resolutions, skipped, i)
        gate = _gate_on_posts(f"gate_{i}", obj, footprint_map, components, others, arena, config)
        posts = gate.gate_post_centres_m()

        def near_post(points_m: np.ndarray, posts: np.ndarray = posts) -> np.ndarray:
            d = np.linalg.norm(np.asarray(points_m)[:, None, :] - posts[None, :, :], axis=2)
            return d.min(axis=1) <= GATE_POST_REACH_M

        components = [
            c
            for c in components
            if not near_post(c.points_m).all()
            and not _within_gate(c, points[i], others, config.match_distance_m)
        ]
        on_posts |= {j for j in doubtful_poles if near_post(points[j][None, :])[0]}
        posted.append((i, gate))
    return posted, components, on_posts


def _maybe_post(obj: DetectedObject, resolution: PhraseResolution) -> bool:
    """Whether a detection may be one of a gate's posts read as a pole (a doubtful pole)."""
    return resolution.class_name == "cylinder" and obj.confidence < POST_AS_POLE_MAX_CONFIDENCE


def _not_its_posts_m(
    objects: Sequence[DetectedObject], resolutions: Sequence[PhraseResolution], skipped: set[int], gate: int
) -> list[np.ndarray]:
    """(2,) floor points of the detections that are other obstacles than the gate detection ``gate`` and its
    posts: all but ``gate``, those in ``skipped`` and the doubtful poles."""
    return [
        np.array([o.x_m, o.y_m])
        for j, (o, r) in enumerate(zip(objects, resolutions, strict=True))
        if j != gate and j not in skipped and not _maybe_post(o, r)
    ]


def _where_posts_may_be(
    footprint_map: FootprintMap,
    components: Sequence[Component],
    others_m: Sequence[np.ndarray],
    arena: Arena,
    reach_m: float,
) -> np.ndarray:
    """(S, S) the map's obstacle probability with every component within ``reach_m`` of a detection among
    ``others_m`` (another obstacle's footprint) set to 0, with the halo ``GATE_POST_REACH_M`` around it that the
    threshold left."""
    blocked = np.zeros(footprint_map.occupied.shape, dtype=bool)
    for c in components:
        if any(_component_distance_m(c, p) <= reach_m for p in others_m):
            u, v = np.rint(c.pixels_uv).astype(int).T
            blocked[v, u] = True
    if blocked.any():
        halo_px = math.ceil(GATE_POST_REACH_M * blocked.shape[1] / arena.width_m)
        blocked = ndimage.binary_dilation(blocked, iterations=halo_px)
    return np.where(blocked, 0.0, footprint_map.occupied)


def _within_gate(
    component: Component, point_m: np.ndarray, others_m: Sequence[np.ndarray], margin_m: float
) -> bool:
    """Whether ``component`` lies wholly within half the largest gate's span plus ``margin_m`` of a gate detected
    at ``point_m`` and no nearer to any detection among ``others_m`` (a part of that gate's footprint)."""
    radius_m = largest_footprint_m("gate")[0] / 2 + margin_m
    if float(np.max(np.linalg.norm(component.points_m - point_m, axis=1))) > radius_m:
        return False
    own = _component_distance_m(component, point_m)
    return all(_component_distance_m(component, p) >= own for p in others_m)


def _gates_read_twice(objects: Sequence[DetectedObject], resolutions: Sequence[PhraseResolution]) -> set[int]:
    """Indices of the gate detections within half the narrowest gate opening of a more confident one.

    Both lie between the same two posts, so they are one gate read twice (a peak on each side of its bar).
    Kept apart, each would claim one post and grow it to a whole gate of its own.
    """
    gates = sorted(
        (i for i, r in enumerate(resolutions) if not r.ignored and r.class_name == "gate"),
        key=lambda i: -objects[i].confidence,
    )
    kept: list[int] = []
    twice: set[int] = set()
    for i in gates:
        near = (math.hypot(objects[i].x_m - objects[j].x_m, objects[i].y_m - objects[j].y_m) for j in kept)
        if any(d < GATE_OPENING_M[0] / 2 for d in near):
            twice.add(i)
        else:
            kept.append(i)
    return twice


def _join_gate_posts(
    components: Sequence[Component],
    objects: Sequence[DetectedObject],
    resolutions: Sequence[PhraseResolution],
    skipped: set[int],
    margin_m: float,
) -> tuple[list[Component], dict[int, int]]:
    """``components`` with the parts of each detected gate joined into one component, and which component
    each such gate detection (by index) owns; the detections in ``skipped`` do not count.

    A gate stands on two posts: its footprint is two blobs (the bar between them is above the floor), and the
    detection sits between them. Every component lying wholly within half the largest gate's span plus
    ``margin_m`` of a gate detection, and nearer to it than to any other detection, is joined into one.
    """
    out = list(components)
    owned: dict[int, Component] = {}
    points = [np.array([o.x_m, o.y_m]) for i, o in enumerate(objects) if i not in skipped]
    for i, (obj, res) in enumerate(zip(objects, resolutions, strict=True)):
        if i in skipped or res.class_name != "gate":
            continue
        point = np.array([obj.x_m, obj.y_m])
        near = [k for k, c in enumerate(out) if _within_gate(c, point, points, margin_m)]
        if len(near) < 2:
            continue
        parts = [out[k] for k in near]
        joined = Component(
            parts[0].label,
            np.concatenate([c.pixels_uv for c in parts]),
            np.concatenate([c.points_m for c in parts]),
            np.concatenate([c.pixel_area_m2 for c in parts]),
        )
        owned = {g: joined if any(c is p for p in parts) else c for g, c in owned.items()}
        owned[i] = joined
        out[near[0]] = joined
        out = [c for k, c in enumerate(out) if k not in near[1:]]
    index = {id(c): k for k, c in enumerate(out)}
    return out, {g: index[id(c)] for g, c in owned.items()}


def _segment(
    image: np.ndarray,
    camera,
    arena: Arena,
    config: PerceptionConfig,
    background: np.ndarray | None,
    segmenter: FootprintSegmenter | None,
) -> tuple[Segmentation, FootprintMap | None]:
    """The footprint components of ``image`` and the learned footprint map (None without one); see the module
    docstring."""
    if background is not None or config.footprints == "floor-colour":
        return segment_obstacles(image, camera, arena, config.segmentation, background), None
    segmenter = segmenter or shipped_segmenter()
    size = segmenter.image_size_px
    view = rectify_to_topview(image, camera, (arena.width_m, arena.height_m), size, max_missing_fraction=1.0)
    footprint_map = segmenter.segment([view.image])[0]
    segmentation = segment_footprint_map(footprint_map.occupied, view.camera, arena, config.segmentation)
    return segmentation, footprint_map


def _segmenter_class(
    footprint_map: FootprintMap | None, component: Component, min_share: float
) -> tuple[str, float] | None:
    """The obstacle class the footprint map gives ``component`` and its share of the component's obstacle
    probability, when that class is named (not ``unknown``) and its share is at least ``min_share``."""
    if footprint_map is None or min_share > 1.0:
        return None
    u, v = np.rint(component.pixels_uv).astype(int).T
    mass = footprint_map.probabilities[1:, v, u].mean(axis=1)
    best = int(np.argmax(mass))
    name, share = footprint_map.class_names[1 + best], float(mass[best] / max(mass.sum(), 1e-12))
    if name == UNKNOWN_CLASS or name not in OBSTACLE_KINDS or share < min_share:
        return None
    return name, share


def _kept_unseen(
    obj: DetectedObject,
    class_name: str,
    config: PerceptionConfig,
    classifier: CropClassifier | None,
    image: np.ndarray,
    camera,
) -> bool:
    """Whether a detection no learned footprint supports stands for an obstacle all the same
    (``unseen_pole_min_confidence``, ``unseen_crop_min_confidence``)."""
    if class_name != "cylinder" or obj.confidence < config.unseen_crop_min_confidence:
        return False
    if obj.confidence >= config.unseen_pole_min_confidence:
        return True
    point = np.array([[obj.x_m, obj.y_m]])
    return _crop_class(classifier, image, camera, point, config.crop_class_min_prob) == "cylinder"


def _crop_class(
    classifier: CropClassifier | None,
    image: np.ndarray,
    camera,
    centre_m: np.ndarray,
    min_prob: float,
    with_gates: bool = False,
) -> str | None:
    """The class the crop classifier gives the floor window centred on ``centre_m`` (metres, any shape of 2
    values), when it is a scenario kind (``unknown`` included) and its probability is at least ``min_prob``;
    None otherwise or without one. A gate only ``with_gates``: a window on one of a gate's footprints (a post)
    does not show the gate, one on a gate detection's point does."""
    if classifier is None or min_prob > 1.0:
        return None
    probs = classifier.classify(image, camera, np.reshape(centre_m, (1, 2)))[0]
    best = int(np.argmax(probs))
    name = classifier.class_names[best]
    if probs[best] < min_prob or name not in OBSTACLE_KINDS or (name == "gate" and not with_gates):
        return None
    return name


@functools.cache
def shipped_crop_classifier() -> CropClassifier:
    """The shipped crop classifier, loaded once per process."""
    from impedance_diffusion.perception.crop_classifier import CropClassifier

    return CropClassifier.from_pretrained()


@functools.cache
def shipped_segmenter() -> FootprintSegmenter:
    """The shipped footprint segmenter, loaded once per process."""
    from impedance_diffusion.perception.footprint_model import FootprintSegmenter

    return FootprintSegmenter.from_pretrained()


def changed_obstacles(
    image: np.ndarray,
    background: np.ndarray,
    camera,
    arena: Arena,
    config: SegmentationConfig | None = None,
) -> tuple[Obstacle, ...]:
    """Every blob of ``image`` that differs from the empty-arena ``background``, as an ``unknown`` box obstacle.

    What a mission knows of an image without a reader (``impdiff plan --image --background``): each component
    of the change mask (:func:`~impedance_diffusion.semantics.footprints.segment_obstacles` with the background)
    becomes an obstacle ``unknown_{k}`` with its oriented box footprint and the unknown height.

    Raises:
        InputError: a background of another size than the image.
    """
    check_background(background, image)
    segmentation = segment_obstacles(image, camera, arena, config, background)
    return tuple(
        _make_obstacle(f"{UNKNOWN_CLASS}_{k}", UNKNOWN_CLASS, comp)
        for k, comp in enumerate(segmentation.components, start=1)
    )


def _claimants(
    members: list[int],
    component: Component,
    objects: Sequence[DetectedObject],
    reach_m: float,
    dropped: list[int],
) -> list[int]:
    """The detections among ``members`` that share ``component``: those within ``reach_m`` of it, or, when none
    is, the nearest alone; the others are added to ``dropped``.

    A detection reaches a component farther away only through its class's radius (a lean, a centre off a
    partial footprint); several such detections around one blob would cut it into slivers, one obstacle each.
    """
    if len(members) < 2:
        return members
    dist = {i: _component_distance_m(component, np.array([objects[i].x_m, objects[i].y_m])) for i in members}
    kept = [i for i in members if dist[i] <= reach_m] or [min(members, key=dist.__getitem__)]
    dropped.extend(i for i in members if i not in kept)
    return kept


def _dedupe(
    members: list[int],
    objects: Sequence[DetectedObject],
    resolutions: Sequence[PhraseResolution],
    distance_m: float,
    dropped: list[int],
) -> list[int]:
    """``members`` without the less confident of two same-class detections closer than ``distance_m``."""
    kept: list[int] = []
    for i in sorted(members, key=lambda j: -objects[j].confidence):
        duplicate = any(
            resolutions[j].class_name == resolutions[i].class_name
            and math.hypot(objects[j].x_m - objects[i].x_m, objects[j].y_m - objects[i].y_m) < distance_m
            for j in kept
        )
        if duplicate:
            dropped.append(i)
        else:
            kept.append(i)
    return sorted(kept)


def default_mission_points(
    obstacles: Sequence[Obstacle], arena: Arena, clearance_m: float = 0.35, step_m: float = 0.05
) -> tuple[tuple[float, float], tuple[float, float]]:
    """A start near the arena's left middle and a goal near its right middle, each clear of the obstacles.

    Each is the grid point (``step_m``) nearest to ``(0.2 W, H / 2)`` resp. ``(0.8 W, H / 2)`` with at least
    ``clearance_m`` to every footprint and to the arena edge (less clearance when none has that much).

    Raises:
        InputError: the arena has no free point at all.
    """
    xs = np.arange(step_m / 2, arena.width_m, step_m)
    ys = np.arange(step_m / 2, arena.height_m, step_m)
    gx, gy = np.meshgrid(xs, ys)
    grid = np.stack([gx.ravel(), gy.ravel()], axis=1)
    edge = np.minimum.reduce(
        [grid[:, 0], arena.width_m - grid[:, 0], grid[:, 1], arena.height_m - grid[:, 1]]
    )
    prims = tuple(p for o in obstacles for p in o.footprint(0.0))
    clear = np.minimum(edge, union_signed_distance_m(prims, grid)) if prims else edge
    out = []
    for fx in (0.2, 0.8):
        want = np.array([fx * arena.width_m, arena.height_m / 2])
        for need in (clearance_m, clearance_m / 2, 0.12):
            ok = clear >= need
            if ok.any():
                best = np.flatnonzero(ok)[np.argmin(np.linalg.norm(grid[ok] - want, axis=1))]
                out.append((round(float(grid[best, 0]), 4), round(float(grid[best, 1]), 4)))
                break
        else:
            raise InputError("the perceived obstacles leave no free point in the arena for a start or goal")
    return out[0], out[1]
