"""Perception scored against hand-made annotations of photographs (`impdiff eval perception`).

Every image is judged on a metric grid over its floor (``CELL_M`` cells, the arena frame): an annotated
footprint covers the cells whose centres its pixel polygon contains (each cell centre is projected through the
camera, so any lens works), a perceived obstacle covers the cells inside its footprint. A perceived obstacle
matches a true one (one to one, nearest centres first) when its centre lies on the true footprint or within
``max(MATCH_DISTANCE_M, the true footprint's radius)`` of its centre.

Metrics, over all images and per class:

- ``recall``: matched true obstacles / true obstacles; ``precision``: matched perceived / perceived;
- ``class_accuracy``: matched pairs whose class is right / matched pairs;
- ``centre_error``: distance between matched centres (metres with a camera, else pixels of the image);
- ``footprint_coverage``: the share of each true footprint inside some perceived footprint (mean, min,
  ``covered_90``: the share of obstacles >= 90 % covered, ``uncovered``: obstacles < 50 % covered);
- ``false_floor_share``: the share of the free floor (seen floor outside every true footprint and outside
  ``not_floor_px``) that perceived footprints cover; ``bare_floor_obstacles``: perceived obstacles that match
  none and touch no true footprint.

Without a camera an image is taken as an orthographic top view whose longer side spans ``NOMINAL_VIEW_M``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.path import Path as PolygonPath

from impedance_diffusion.errors import ConfigError, InputError
from impedance_diffusion.evaluation.perception_annotations import (
    CLASSES,
    AnnotatedImage,
    canonical_class,
)
from impedance_diffusion.world.cameras import Camera, OrthoTopCamera, inside_image, parse_camera_spec
from impedance_diffusion.world.scenario import Arena, Obstacle

logger = logging.getLogger(__name__)

#: Side of a floor grid cell, metres.
CELL_M = 0.02
#: A perceived centre this close to a true centre matches (or within the true footprint's radius), metres.
MATCH_DISTANCE_M = 0.30
#: Floor span of an image's longer side when no camera is given, metres (an office ceiling camera's view).
NOMINAL_VIEW_M = 8.0
#: A footprint covered at least this much counts as covered; under ``UNCOVERED_BELOW`` it has none.
COVERED_SHARE = 0.9
UNCOVERED_BELOW = 0.5


@dataclass(frozen=True)
class FloorGrid:
    """The cells of ``[0, W] x [0, H]`` metres; ``points_m`` (N, 2) are their centres, row-major (y up)."""

    width_m: float
    height_m: float
    cell_m: float = CELL_M

    @property
    def shape(self) -> tuple[int, int]:
        return max(1, round(self.height_m / self.cell_m)), max(1, round(self.width_m / self.cell_m))

    @property
    def points_m(self) -> np.ndarray:
        rows, cols = self.shape
        y, x = np.mgrid[0:rows, 0:cols]
        return np.stack(
            [(x.ravel() + 0.5) * self.width_m / cols, (y.ravel() + 0.5) * self.height_m / rows], 1
        )

    @property
    def cell_area_m2(self) -> float:
        rows, cols = self.shape
        return self.width_m * self.height_m / (rows * cols)


@dataclass(frozen=True)
class FloorObject:
    """An obstacle on the floor grid: its scored class, centre (metres) and footprint cells (N,) bool."""

    class_name: str
    centre_m: tuple[float, float]
    cells: np.ndarray


def polygon_cells(polygon_px: np.ndarray, cells_px: np.ndarray) -> np.ndarray:
    """(N,) bool: the cells whose centres, projected to pixels ``cells_px`` (N, 2), lie in ``polygon_px``."""
    ok = np.isfinite(cells_px).all(axis=1)
    out = np.zeros(len(cells_px), dtype=bool)
    out[ok] = PolygonPath(np.asarray(polygon_px, float)).contains_points(cells_px[ok])
    return out


def annotated_objects(annotation: AnnotatedImage, grid: FloorGrid, cells_px: np.ndarray) -> list[FloorObject]:
    """The annotated obstacles of an image on ``grid`` (``cells_px``: the grid's cells in image pixels).

    An obstacle none of whose footprint lies on the grid's floor is left out (it stands outside the arena).
    """
    points = grid.points_m
    out = []
    for obj in annotation.objects:
        cells = polygon_cells(obj.polygon_px, cells_px)
        if not cells.any():
            continue
        centre = points[cells].mean(axis=0)
        out.append(FloorObject(obj.class_name, (float(centre[0]), float(centre[1])), cells))
    return out


def obstacle_objects(obstacles: Sequence[Obstacle], grid: FloorGrid) -> list[FloorObject]:
    """Perceived obstacles on ``grid``: each one's footprint cells, centre and scored class."""
    points = grid.points_m
    return [
        FloorObject(canonical_class(o.kind), (float(o.x_m), float(o.y_m)), o.signed_distance_m(points) <= 0.0)
        for o in obstacles
    ]


def _radius_m(obj: FloorObject, points_m: np.ndarray) -> float:
    return float(np.max(np.linalg.norm(points_m[obj.cells] - np.asarray(obj.centre_m), axis=1)))


def match_objects(
    truth: Sequence[FloorObject], perceived: Sequence[FloorObject], grid: FloorGrid
) -> list[tuple[int, int, float]]:
    """One-to-one matches ``(true index, perceived index, centre distance m)``, nearest centres first."""
    points = grid.points_m
    rows, cols = grid.shape
    candidates = []
    for i, t in enumerate(truth):
        reach = max(MATCH_DISTANCE_M, _radius_m(t, points))
        for j, p in enumerate(perceived):
            d = float(np.hypot(t.centre_m[0] - p.centre_m[0], t.centre_m[1] - p.centre_m[1]))
            col = int(np.clip(p.centre_m[0] / grid.width_m * cols, 0, cols - 1))
            row = int(np.clip(p.centre_m[1] / grid.height_m * rows, 0, rows - 1))
            on_footprint = bool(t.cells[row * cols + col])
            if d <= reach or on_footprint:
                candidates.append((d, i, j))
    used_t, used_p, out = set(), set(), []
    for d, i, j in sorted(candidates):
        if i not in used_t and j not in used_p:
            used_t.add(i)
            used_p.add(j)
            out.append((i, j, d))
    return sorted(out)


@dataclass
class _Tally:
    """Counts and sums a metric block is made of."""

    n_true: int = 0
    n_perceived: int = 0
    matched_true: int = 0
    matched_perceived: int = 0
    class_right: int = 0
    centre_errors: list[float] = field(default_factory=list)
    coverages: list[float] = field(default_factory=list)

    def metrics(self) -> dict[str, Any]:
        def share(a: int, b: int) -> float | None:
            return round(a / b, 4) if b else None

        cov = np.asarray(self.coverages, float)
        err = np.asarray(self.centre_errors, float)
        return {
            "true": self.n_true,
            "perceived": self.n_perceived,
            "matched": self.matched_true,
            "recall": share(self.matched_true, self.n_true),
            "precision": share(self.matched_perceived, self.n_perceived),
            "class_accuracy": share(self.class_right, self.matched_true),
            "centre_error_mean": round(float(err.mean()), 4) if err.size else None,
            "centre_error_max": round(float(err.max()), 4) if err.size else None,
            "footprint_coverage_mean": round(float(cov.mean()), 4) if cov.size else None,
            "footprint_coverage_min": round(float(cov.min()), 4) if cov.size else None,
            "covered_90": share(int((cov >= COVERED_SHARE).sum()), cov.size),
            "uncovered": int((cov < UNCOVERED_BELOW).sum()),
        }


def score_image(
    truth: Sequence[FloorObject],
    perceived: Sequence[FloorObject],
    floor: np.ndarray,
    grid: FloorGrid,
    unit_m: float = 1.0,
) -> dict[str, Any]:
    """Counts of one image: per class tallies (``"all"`` too), the free-floor cells covered and the false
    obstacles on bare floor (unmatched perceived obstacles touching no true footprint).

    Args:
        truth, perceived: the obstacles on ``grid``.
        floor: (N,) bool, the grid cells that are seen floor (the camera sees them, not ``not_floor_px``).
        grid: the floor grid.
        unit_m: metres per unit the centre errors are counted in (1: metres; a pixel's size: pixels).
    """
    tallies = {name: _Tally() for name in ("all", *CLASSES)}
    union = np.zeros(len(floor), dtype=bool)
    for p in perceived:
        union |= p.cells
        for key in ("all", p.class_name):
            tallies[key].n_perceived += 1
    matches = match_objects(truth, perceived, grid)
    by_true = {i: (j, d) for i, j, d in matches}
    for i, t in enumerate(truth):
        coverage = float((t.cells & union).sum() / t.cells.sum())
        for key in ("all", t.class_name):
            tally = tallies[key]
            tally.n_true += 1
            tally.coverages.append(coverage)
            if i in by_true:
                j, d = by_true[i]
                tally.matched_true += 1
                tally.centre_errors.append(d / unit_m)
                tally.class_right += int(perceived[j].class_name == t.class_name)
    for _, j, _ in matches:
        for key in ("all", perceived[j].class_name):
            tallies[key].matched_perceived += 1
    occupied = np.zeros(len(floor), dtype=bool)
    for t in truth:
        occupied |= t.cells
    free = floor & ~occupied
    matched = {j for _, j, _ in matches}
    bare = sum(1 for j, p in enumerate(perceived) if j not in matched and not (p.cells & occupied).any())
    return {
        "tallies": tallies,
        "free_cells": int(free.sum()),
        "false_cells": int((free & union).sum()),
        "bare_floor_obstacles": bare,
    }


def _merge(into: dict[str, _Tally], other: dict[str, _Tally]) -> None:
    for key, tally in other.items():
        target = into[key]
        for name in ("n_true", "n_perceived", "matched_true", "matched_perceived", "class_right"):
            setattr(target, name, getattr(target, name) + getattr(tally, name))
        target.centre_errors.extend(tally.centre_errors)
        target.coverages.extend(tally.coverages)


def image_setup(
    annotation: AnnotatedImage, width_px: int, height_px: int, camera_spec: str | None
) -> tuple[Camera, Arena, float, str]:
    """The camera, arena, unit scale (metres per reported unit) and unit name an image is judged in.

    ``camera_spec`` (``--camera``) wins over the annotation's; with neither the image is an orthographic top
    view ``NOMINAL_VIEW_M`` across and distances are reported in pixels.
    """
    spec = camera_spec or annotation.camera
    if spec is None:
        scale = NOMINAL_VIEW_M / max(width_px, height_px)
        w_m, h_m = width_px * scale, height_px * scale
        return OrthoTopCamera(w_m, h_m, width_px, height_px), Arena(w_m, h_m), scale, "px"
    camera, (w_m, h_m) = parse_camera_spec(spec, width_px, height_px, annotation.arena_m)
    return camera, Arena(w_m, h_m), 1.0, "m"


def evaluate_perception(
    images_dir: str | Path,
    annotations: Sequence[AnnotatedImage],
    perceive: Callable[
        [np.ndarray, Camera, Arena, AnnotatedImage], Sequence[Obstacle] | Sequence[FloorObject]
    ],
    camera_spec: str | None = None,
    cell_m: float = CELL_M,
) -> dict[str, Any]:
    """Score ``perceive`` on every annotated image of ``images_dir``.

    Args:
        images_dir: the folder of the images.
        annotations: the true obstacles per image.
        perceive: ``(image, camera, arena, annotation) -> perceived obstacles`` (``Obstacle`` in metres, or
            ready :class:`FloorObject` on the image's grid).
        camera_spec: a camera for every image (None: each annotation's, else a nominal top view).
        cell_m: floor grid cell side, metres.

    Returns:
        ``{"centre_error_unit": "m" | "px", "overall": metrics, "per_class": {class: metrics}, "images": [...]}``.

    Raises:
        InputError: a missing or unreadable image.
    """
    from impedance_diffusion.image_io import read_image

    folder = Path(images_dir)
    if not folder.is_dir():
        raise InputError(f"--images {folder}: not a folder")
    all_counts, images, units = [], [], set()
    for annotation in annotations:
        path = folder / annotation.file
        if not path.is_file():
            raise InputError(f"{path}: annotated image not found")
        image = read_image(str(path))
        height_px, width_px = image.shape[:2]
        camera, arena, scale, unit = image_setup(annotation, width_px, height_px, camera_spec)
        units.add(unit)
        grid = FloorGrid(arena.width_m, arena.height_m, cell_m)
        cells_px = camera.metres_to_pixels(grid.points_m)
        floor = inside_image(cells_px, width_px, height_px)
        for polygon in annotation.not_floor_px:
            floor &= ~polygon_cells(polygon, cells_px)
        truth = annotated_objects(annotation, grid, cells_px)
        found = list(perceive(image, camera, arena, annotation))
        perceived = found if all(isinstance(o, FloorObject) for o in found) else obstacle_objects(found, grid)
        counts = score_image(truth, perceived, floor, grid, scale)
        all_counts.append(counts)
        summary = counts["tallies"]["all"].metrics()
        summary["false_floor_share"] = _share(counts["false_cells"], counts["free_cells"])
        images.append({"file": annotation.file, "arena_m": [arena.width_m, arena.height_m], **summary})
        logger.info(
            "%s: %d true, %d perceived, %d matched",
            annotation.file,
            summary["true"],
            summary["perceived"],
            summary["matched"],
        )
    if len(units) > 1:
        raise ConfigError("some images have a camera and some not: centre errors would mix metres and pixels")
    return {"centre_error_unit": units.pop(), **summarise_counts(all_counts), "images": images}


def summarise_counts(per_image: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Overall and per-class metrics of several images' :func:`score_image` counts.

    Returns:
        ``{"overall": metrics with false_floor_share, "per_class": {class: metrics}}`` (classes seen only).
    """
    total = {name: _Tally() for name in ("all", *CLASSES)}
    free_cells = false_cells = bare = 0
    for counts in per_image:
        _merge(total, counts["tallies"])
        free_cells += counts["free_cells"]
        false_cells += counts["false_cells"]
        bare += counts["bare_floor_obstacles"]
    overall = total["all"].metrics() | {
        "false_floor_share": _share(false_cells, free_cells),
        "bare_floor_obstacles": bare,
    }
    per_class = {k: total[k].metrics() for k in CLASSES if total[k].n_true or total[k].n_perceived}
    return {"overall": overall, "per_class": per_class}


def _share(part: int, whole: int) -> float | None:
    return round(part / whole, 4) if whole else None


def annotation_perception(perceived: Sequence[AnnotatedImage], cell_m: float = CELL_M) -> Callable:
    """A ``perceive`` for :func:`evaluate_perception` that reads the obstacles of another annotation file."""
    by_file = {a.file: a for a in perceived}

    def perceive(
        image: np.ndarray, camera: Camera, arena: Arena, annotation: AnnotatedImage
    ) -> list[FloorObject]:
        if annotation.file not in by_file:
            raise InputError(f"the perception file has no entry for {annotation.file}")
        grid = FloorGrid(arena.width_m, arena.height_m, cell_m)
        return annotated_objects(by_file[annotation.file], grid, camera.metres_to_pixels(grid.points_m))

    return perceive
