"""Training and evaluation data of the footprint segmenter: top views and per-pixel class maps.

Two sources, both in the arena's square top view the segmenter reads:

* photoreal frames (:mod:`impedance_diffusion.data.photoreal_data`), rectified through the camera stored with
  each frame; the target is the frame's stored footprint map (every obstacle's base at ``t = 0``), each
  obstacle's pixels labelled with its class, or, for a top view of another size than the stored map, the
  frame's stored scenario rasterised at that size (the same pixel-centre rule the stored map was drawn by);
* flat-look renders (:func:`~impedance_diffusion.perception.detector_data.render_sample`), whose target is
  rasterised from the scene through the render's own camera (walls are ``unknown``: something stands there).

Label values index :data:`~impedance_diffusion.perception.footprint_model.FOOTPRINT_CLASSES` (0: free floor).
Batches are a pure function of ``(seed, step)``, so a resumed run sees exactly the data an unbroken one saw.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import torch

from impedance_diffusion.data.photoreal_data import iter_split, record_scenario
from impedance_diffusion.perception.detector_data import DetectorDataConfig, render_sample
from impedance_diffusion.perception.footprint_model import FOOTPRINT_CLASSES
from impedance_diffusion.world.rectify import rectify_to_topview
from impedance_diffusion.world.scenario import Scenario

logger = logging.getLogger(__name__)

UNKNOWN_LABEL = FOOTPRINT_CLASSES.index("unknown")


def class_label(kind: str) -> int:
    """The label of an obstacle of ``kind`` (kinds that are no class of the segmenter are ``unknown``)."""
    return FOOTPRINT_CLASSES.index(kind) if kind in FOOTPRINT_CLASSES[1:] else UNKNOWN_LABEL


def labels_from_instances(instance_map: np.ndarray, kinds: tuple[str, ...]) -> np.ndarray:
    """(S, S) uint8 labels of a stored footprint map (0 floor, ``k + 1`` obstacle ``k`` of kind ``kinds[k]``)."""
    lut = np.zeros(256, dtype=np.uint8)
    for k, kind in enumerate(kinds):
        lut[k + 1] = class_label(kind)
    return lut[instance_map]


def scenario_labels(scenario: Scenario, camera, width_px: int, height_px: int) -> np.ndarray:
    """(H, W) uint8 labels of ``scenario`` at ``t = 0`` seen through ``camera`` (pixel centres)."""
    v, u = np.mgrid[0:height_px, 0:width_px]
    metres = camera.pixels_to_metres(np.stack([u.ravel(), v.ravel()], axis=1).astype(float))
    out = np.zeros(len(metres), dtype=np.uint8)
    for obstacle in scenario.obstacles:
        out[obstacle.signed_distance_m(metres) <= 0.0] = class_label(obstacle.kind)
    return out.reshape(height_px, width_px)


def load_photoreal_footprints(
    split_dir: str | Path, image_size_px: int, limit: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The frames of a photoreal split as top views (N, S, S, 3) uint8 and their labels (N, S, S) uint8.

    A frame whose stored footprint map is ``image_size_px`` square is labelled from it; any other size is
    labelled from the frame's scenario through the top view's camera (:func:`scenario_labels`).

    Raises:
        InputError: a damaged split.
        ConfigError: a stored scenario that does not validate (labels at another size need it).
    """
    views, labels = [], []
    for record in iter_split(split_dir):
        view = rectify_to_topview(
            record.image, record.camera, record.arena_m, image_size_px, max_missing_fraction=1.0
        )
        views.append(view.image)
        if record.instance_map.shape == (image_size_px, image_size_px):
            labels.append(labels_from_instances(record.instance_map, record.classes))
        else:
            source = f"{split_dir}: {record.record['image']}"
            scenario = record_scenario(record.record, source)
            labels.append(scenario_labels(scenario, view.camera, image_size_px, image_size_px))
        if limit is not None and len(views) >= limit:
            break
    logger.info("%s: %d photoreal frames loaded", split_dir, len(views))
    size = (0, image_size_px, image_size_px)
    if not views:
        return np.zeros((*size, 3), dtype=np.uint8), np.zeros(size, dtype=np.uint8)
    return np.stack(views), np.stack(labels)


def dihedral(array: np.ndarray, k: int) -> np.ndarray:
    """One of the 8 flips / rotations (``k`` in 0..7) of a square (S, S, ...) array."""
    if k & 4:
        array = np.swapaxes(array, 0, 1)
    if k & 1:
        array = array[:, ::-1]
    if k & 2:
        array = array[::-1]
    return np.ascontiguousarray(array)


def jitter_photometric(view: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``view`` with a random exposure, white balance, gamma and sensor noise (what another camera adds)."""
    x = view.astype(np.float32) / 255.0
    x = x ** rng.uniform(0.8, 1.25)
    x = x * rng.uniform(0.75, 1.25) * rng.uniform(0.9, 1.1, size=3).astype(np.float32)
    x = x + rng.normal(0.0, rng.uniform(0.0, 0.03), size=x.shape).astype(np.float32)
    return np.clip(np.rint(x * 255.0), 0, 255).astype(np.uint8)


def flat_sample(rng: np.random.Generator, config: DetectorDataConfig) -> tuple[np.ndarray, np.ndarray]:
    """A flat-look render and its labels (through the render's jittered camera)."""
    sample = render_sample(rng, config)
    size = sample.image.shape[0]
    return sample.image, scenario_labels(sample.scenario, sample.camera, size, size)


def footprint_batch(
    rng: np.random.Generator,
    batch_size: int,
    photoreal: tuple[np.ndarray, np.ndarray] | None,
    photoreal_fraction: float,
    flat: DetectorDataConfig,
) -> dict[str, torch.Tensor]:
    """A training batch: ``images`` (B, 3, S, S) float in [0, 1] and ``labels`` (B, S, S) int64.

    Each item is a photoreal frame (with probability ``photoreal_fraction``, photometrically jittered) or a
    flat-look render, in one of its 8 flips / rotations.
    """
    images, labels = [], []
    for _ in range(batch_size):
        if photoreal is not None and len(photoreal[0]) and rng.random() < photoreal_fraction:
            i = int(rng.integers(len(photoreal[0])))
            image, label = jitter_photometric(photoreal[0][i], rng), photoreal[1][i]
        else:
            image, label = flat_sample(rng, flat)
        k = int(rng.integers(8))
        images.append(dihedral(image, k))
        labels.append(dihedral(label, k))
    x = torch.from_numpy(np.stack(images)).permute(0, 3, 1, 2).float().div_(255.0)
    return {"images": x.contiguous(), "labels": torch.from_numpy(np.stack(labels).astype(np.int64))}
