"""Evaluation of the obstacle detector on held-out augmented renders and on the paper's scenarios.

Detections are matched to ground-truth obstacles one-to-one by nearest centre (Hungarian assignment on
floor distances); pairs farther apart than ``match_radius_m`` are left unmatched. A matched pair with the
right class is a true positive; every other detection is a false positive and every other obstacle a false
negative (a matched pair with the wrong class counts as both). The position error is measured in metres on
the floor, through the camera that rendered the image, over the matched pairs with the right class.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from impedance_diffusion.errors import field_error
from impedance_diffusion.perception.detector_data import DetectorDataConfig, ground_truth, render_sample
from impedance_diffusion.perception.detector_model import DETECTOR_CLASSES
from impedance_diffusion.perception.embedded import EmbeddedReader
from impedance_diffusion.world.render import render_topview
from impedance_diffusion.world.scenario_camera import scenario_camera
from impedance_diffusion.world.scenario_io import load_scenario

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class DetectorEvalConfig:
    """Settings of :func:`evaluate_detector`.

    Attributes:
        num_images: held-out images to render.
        seed: seed of the held-out renders (use one that training never uses).
        match_radius_m: a detection farther than this from every obstacle matches none.
        batch_size: images per network pass.
        data: how the held-out images are rendered.
    """

    num_images: int = 500
    seed: int = 20_250_917
    match_radius_m: float = 0.25
    batch_size: int = 32
    data: DetectorDataConfig = field(default_factory=DetectorDataConfig)

    def __post_init__(self) -> None:
        src = "DetectorEvalConfig"
        for name in ("num_images", "batch_size"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise field_error(src, name, value, "must be an integer >= 1")
        r = self.match_radius_m
        if isinstance(r, bool) or not isinstance(r, int | float) or not (math.isfinite(r) and r > 0):
            raise field_error(src, "match_radius_m", r, "must be a positive number")


@dataclass
class _Counts:
    tp: int = 0
    fp: int = 0
    fn: int = 0

    def f1(self) -> float:
        denom = 2 * self.tp + self.fp + self.fn
        return 1.0 if denom == 0 else 2 * self.tp / denom


@dataclass(frozen=True)
class DetectorEvalResult:
    """Detection quality over a set of images.

    Attributes:
        num_images: images evaluated.
        num_objects: ground-truth obstacles.
        num_detections: detections made.
        true_positives, false_positives, false_negatives: counts over all classes.
        precision, recall, f1: micro-averaged over all classes.
        per_class_f1: F1 of each class (1.0 for a class that never occurs and is never predicted).
        mean_position_error_m: mean floor distance of the true positives to their obstacle, metres.
        max_position_error_m: the largest of those distances, metres.
        confusion: ``confusion[true][predicted]`` counts of matched pairs.
    """

    num_images: int
    num_objects: int
    num_detections: int
    true_positives: int
    false_positives: int
    false_negatives: int
    precision: float
    recall: float
    f1: float
    per_class_f1: dict[str, float]
    mean_position_error_m: float
    max_position_error_m: float
    confusion: dict[str, dict[str, int]]

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form."""
        return dict(self.__dict__)


def match_detections(
    pred_xy_m: np.ndarray, gt_xy_m: np.ndarray, radius_m: float
) -> list[tuple[int, int, float]]:
    """One-to-one matching by nearest centre.

    Args:
        pred_xy_m: (P, 2) detected centres, metres.
        gt_xy_m: (G, 2) true centres, metres.
        radius_m: pairs farther apart are not matched.

    Returns:
        ``(pred_index, gt_index, distance_m)`` of every matched pair (minimum total distance assignment).
    """
    pred, gt = np.asarray(pred_xy_m, float).reshape(-1, 2), np.asarray(gt_xy_m, float).reshape(-1, 2)
    if len(pred) == 0 or len(gt) == 0:
        return []
    dist = np.linalg.norm(pred[:, None, :] - gt[None, :, :], axis=2)
    cost = np.where(dist <= radius_m, dist, 1e6)
    rows, cols = linear_sum_assignment(cost)
    return [
        (int(r), int(c), float(dist[r, c])) for r, c in zip(rows, cols, strict=True) if dist[r, c] <= radius_m
    ]


class DetectionScorer:
    """Accumulates matches over images and summarises them as a :class:`DetectorEvalResult`."""

    def __init__(self, class_names: tuple[str, ...] = DETECTOR_CLASSES, match_radius_m: float = 0.25) -> None:
        self.class_names = class_names
        self.radius_m = match_radius_m
        self.total = _Counts()
        self.per_class = {n: _Counts() for n in class_names}
        self.confusion = {t: dict.fromkeys(class_names, 0) for t in class_names}
        self.errors_m: list[float] = []
        self.num_images = self.num_objects = self.num_detections = 0

    def add(
        self, pred_cls: np.ndarray, pred_xy_m: np.ndarray, gt_cls: np.ndarray, gt_xy_m: np.ndarray
    ) -> None:
        """Score one image: class indices (P,) / (G,) and floor centres (P, 2) / (G, 2) in metres."""
        pred_cls, gt_cls = np.asarray(pred_cls, int).ravel(), np.asarray(gt_cls, int).ravel()
        matches = match_detections(pred_xy_m, gt_xy_m, self.radius_m)
        hit_pred, hit_gt = set(), set()
        for p, g, dist in matches:
            true, guess = self.class_names[gt_cls[g]], self.class_names[pred_cls[p]]
            self.confusion[true][guess] += 1
            if true == guess:
                hit_pred.add(p)
                hit_gt.add(g)
                self.errors_m.append(dist)
                self.per_class[true].tp += 1
        for p in set(range(len(pred_cls))) - hit_pred:
            self.per_class[self.class_names[pred_cls[p]]].fp += 1
        for g in set(range(len(gt_cls))) - hit_gt:
            self.per_class[self.class_names[gt_cls[g]]].fn += 1
        self.total.tp += len(hit_gt)
        self.total.fp += len(pred_cls) - len(hit_pred)
        self.total.fn += len(gt_cls) - len(hit_gt)
        self.num_images += 1
        self.num_objects += len(gt_cls)
        self.num_detections += len(pred_cls)

    def result(self) -> DetectorEvalResult:
        t = self.total
        errors = np.asarray(self.errors_m)
        return DetectorEvalResult(
            num_images=self.num_images,
            num_objects=self.num_objects,
            num_detections=self.num_detections,
            true_positives=t.tp,
            false_positives=t.fp,
            false_negatives=t.fn,
            precision=t.tp / max(t.tp + t.fp, 1),
            recall=t.tp / max(t.tp + t.fn, 1),
            f1=t.f1(),
            per_class_f1={n: c.f1() for n, c in self.per_class.items()},
            mean_position_error_m=float(errors.mean()) if errors.size else float("nan"),
            max_position_error_m=float(errors.max()) if errors.size else float("nan"),
            confusion=self.confusion,
        )


def evaluate_detector(reader: EmbeddedReader, config: DetectorEvalConfig | None = None) -> DetectorEvalResult:
    """Class F1 and position error of ``reader`` on freshly rendered held-out images.

    Positions are taken in the rendered image's pixels and projected through the camera that made the image
    (the reader's own camera, if any, is not used).
    """
    threshold = reader.decode.score_threshold
    return evaluate_thresholds(reader, (threshold,), config)[threshold]


def evaluate_thresholds(
    reader: EmbeddedReader, thresholds: Iterable[float], config: DetectorEvalConfig | None = None
) -> dict[float, DetectorEvalResult]:
    """:func:`evaluate_detector` at several score thresholds, from one pass over the same images.

    Returns:
        One result per threshold (the reader's own threshold is ignored).
    """
    config = config or DetectorEvalConfig()
    levels = sorted({float(t) for t in thresholds})
    if not levels:
        raise field_error("evaluate_thresholds", "thresholds", thresholds, "give at least one threshold")
    low = EmbeddedReader(reader.model, replace(reader.decode, score_threshold=levels[0]))
    rng = np.random.default_rng(config.seed)
    scorers = {t: DetectionScorer(reader.class_names, config.match_radius_m) for t in levels}
    done = 0
    while done < config.num_images:
        count = min(config.batch_size, config.num_images - done)
        samples = [render_sample(rng, config.data) for _ in range(count)]
        for sample, det in zip(samples, low.detect([s.image for s in samples]), strict=True):
            pred_m = sample.camera.pixels_to_metres(det.centres_px).reshape(-1, 2)
            for t, scorer in scorers.items():
                keep = det.scores >= t
                scorer.add(det.class_ids[keep], pred_m[keep], sample.class_ids, sample.centres_m)
        done += count
    return {t: scorer.result() for t, scorer in scorers.items()}


@dataclass(frozen=True)
class ScenarioCheck:
    """The detector on one scenario's clean render.

    Attributes:
        name: scenario name.
        expected: sorted class names of its obstacles.
        detected: sorted class names of the detections.
        classes_ok: every obstacle matched by a detection of its class, no extra detection.
        max_error_m: largest floor distance of a matched pair (nan when nothing matched).
    """

    name: str
    expected: tuple[str, ...]
    detected: tuple[str, ...]
    classes_ok: bool
    max_error_m: float


def check_scenarios(
    reader: EmbeddedReader,
    paths: Iterable[str | Path],
    image_size_px: int = 128,
    match_radius_m: float = 0.25,
) -> list[ScenarioCheck]:
    """Render each scenario file top-down (orthographic, default colours) and compare the detections."""
    checks = []
    for path in paths:
        scenario = load_scenario(path)
        camera = scenario_camera(scenario, image_size_px)
        image = render_topview(scenario, camera)
        gt_cls, _, gt_m, _ = ground_truth(scenario, camera)
        det = reader.detect([image])[0]
        pred_m = camera.pixels_to_metres(det.centres_px) if len(det.class_ids) else np.zeros((0, 2))
        scorer = DetectionScorer(reader.class_names, match_radius_m)
        scorer.add(det.class_ids, pred_m, gt_cls, gt_m)
        res = scorer.result()
        checks.append(
            ScenarioCheck(
                name=scenario.name,
                expected=tuple(sorted(reader.class_names[c] for c in gt_cls)),
                detected=tuple(sorted(reader.class_names[c] for c in det.class_ids)),
                classes_ok=res.false_positives == 0 and res.false_negatives == 0,
                max_error_m=res.max_position_error_m,
            )
        )
    return checks
