"""DiffusionPlanner: the top-view diffusion planner behind the ``Planner`` protocol (``planning.base``).

Image (any size) -> resized to the model's grid -> K candidate masks denoised in one batch with start/goal
inpainting -> a path extracted from each -> the best kept -> scaled back to the input's pixels.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable, Sequence

import numpy as np
import torch
from PIL import Image

from impedance_diffusion.errors import InputError, short_repr
from impedance_diffusion.planning.base import Plan
from impedance_diffusion.planning.diffusion.config import ExtractionConfig, SamplerConfig
from impedance_diffusion.planning.diffusion.extract import (
    ExtractedPath,
    extract_path,
    probability_from_x0,
    select_best,
)
from impedance_diffusion.planning.diffusion.masks import TRAJECTORY_CHANNEL, endpoint_blobs
from impedance_diffusion.planning.diffusion.model import TopViewDiffusionModel, sampler_defaults
from impedance_diffusion.planning.diffusion.sampler import make_scheduler, sample_masks, scheduler_name

logger = logging.getLogger(__name__)

PixelsToMetres = Callable[[np.ndarray], np.ndarray]


def to_rgb_uint8(image: np.ndarray) -> np.ndarray:
    """Convert greyscale / RGBA / 16-bit / float-in-[0, 1] images to (H, W, 3) uint8.

    Alpha is dropped; 16-bit values are scaled by 255/65535; float images must lie in [0, 1].

    Raises:
        InputError: anything else (wrong rank or channels, NaN, out-of-range floats, other dtypes, empty).
    """
    img = np.asarray(image)
    if img.ndim == 2:
        img = img[..., None]
    if img.ndim != 3 or img.shape[2] not in (1, 3, 4) or img.shape[0] < 1 or img.shape[1] < 1:
        raise InputError(f"image must be (H, W), (H, W, 1), (H, W, 3) or (H, W, 4), got shape {img.shape}")
    if img.shape[2] == 1:
        img = np.repeat(img, 3, axis=2)
    img = img[..., :3]
    if img.dtype == np.uint8:
        return np.ascontiguousarray(img)
    if img.dtype == np.uint16:
        return np.round(img.astype(np.float64) * (255.0 / 65535.0)).astype(np.uint8)
    if np.issubdtype(img.dtype, np.floating):
        if not np.all(np.isfinite(img)) or img.min() < 0.0 or img.max() > 1.0:
            raise InputError("float images must be finite and lie in [0, 1]")
        return np.round(img.astype(np.float64) * 255.0).astype(np.uint8)
    raise InputError(f"unsupported image dtype {img.dtype} (use uint8, uint16 or float in [0, 1])")


MIN_START_GOAL_PX = 0.5
"""Start and goal closer than this (input pixels) are the same point: there is nothing to plan."""


def _check_point(uv: Sequence[float], h: int, w: int, what: str) -> np.ndarray:
    p = np.asarray(uv, dtype=np.float64).reshape(-1)
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        raise InputError(f"{what} must be a finite (u, v) pair, got {short_repr(uv)}")
    if not (-0.5 <= p[0] <= w - 0.5 and -0.5 <= p[1] <= h - 0.5):
        raise InputError(f"{what} ({p[0]:g}, {p[1]:g}) px is outside the {w}x{h} image")
    return p


def _scale_uv(uv: np.ndarray, src_wh: tuple[int, int], dst_wh: tuple[int, int]) -> np.ndarray:
    """Pixel-centre-aligned rescaling of ``(u, v)`` points between image sizes."""
    scale = np.array([dst_wh[0] / src_wh[0], dst_wh[1] / src_wh[1]])
    return (np.asarray(uv, dtype=np.float64) + 0.5) * scale - 0.5


class DiffusionPlanner:
    """Top-view diffusion planner (the paper's Diffusion Planner 1, with spatial conditioning).

    Args:
        model: trained denoiser.
        sampler: sampler settings (the checkpoint's defaults when loaded with ``from_pretrained``).
        extraction: probability map -> path settings.
        pixels_to_metres: optional callable mapping (N, 2) input-image pixels ``(u, v)`` to (N, 2) metres
            ``(x, y)``; when given, ``Plan.path_m`` is filled.
    """

    name = "diffusion"

    def __init__(
        self,
        model: TopViewDiffusionModel,
        sampler: SamplerConfig | None = None,
        extraction: ExtractionConfig | None = None,
        pixels_to_metres: PixelsToMetres | None = None,
    ) -> None:
        self.model = model.eval()
        self.sampler = sampler or SamplerConfig()
        self.extraction = extraction or ExtractionConfig()
        self.pixels_to_metres = pixels_to_metres
        make_scheduler(model.config, self.sampler)  # fail now on steps > T

    @property
    def image_size_px(self) -> int:
        """Side of the square image the network sees, pixels (the model config's ``sample_size``)."""
        return int(self.model.config.sample_size)

    @classmethod
    def from_pretrained(
        cls,
        path: str | os.PathLike,
        sampler: SamplerConfig | None = None,
        extraction: ExtractionConfig | None = None,
        device: str | torch.device = "cpu",
        pixels_to_metres: PixelsToMetres | None = None,
    ) -> DiffusionPlanner:
        """Load a checkpoint folder; ``sampler=None`` uses the sampler defaults stored in it.

        Raises:
            CheckpointError: missing / corrupt / wrong-type checkpoint.
        """
        model = TopViewDiffusionModel.from_pretrained(path, device=device)
        return cls(model, sampler or sampler_defaults(path), extraction, pixels_to_metres)

    def plan(self, image: np.ndarray, start_px: tuple[float, float], goal_px: tuple[float, float]) -> Plan:
        """Plan on one image; see :meth:`plan_batch` (``plan(x, s, g) == plan_batch([x], [s], [g])[0]``)."""
        return self.plan_batch([image], [start_px], [goal_px])[0]

    def plan_batch(
        self,
        images: Sequence[np.ndarray],
        starts: Sequence[tuple[float, float]],
        goals: Sequence[tuple[float, float]],
    ) -> list[Plan]:
        """Plan several queries, batching queries x candidates through the network.

        Args:
            images: Q images (H, W, 3) uint8 of any size (greyscale, RGBA, 16-bit and float in [0, 1]
                are converted).
            starts: Q start points ``(u, v)`` in input-image pixels.
            goals: Q goal points ``(u, v)`` in input-image pixels.

        Returns:
            Q plans; ``path_px`` in input pixels, ``probability`` the (H, W) map at the input resolution,
            ``inference_ms`` the batch wall time divided by Q.

        Raises:
            InputError: unusable image, start/goal outside the image, mismatched lengths.
        """
        if not (len(images) == len(starts) == len(goals)):
            raise InputError(f"got {len(images)} images, {len(starts)} starts and {len(goals)} goals")
        if len(images) == 0:
            return []
        t0 = time.perf_counter()
        cfg = self.model.config
        size = cfg.sample_size
        rgb = [to_rgb_uint8(im) for im in images]
        sizes_wh = [(im.shape[1], im.shape[0]) for im in rgb]
        s_in = [_check_point(s, wh[1], wh[0], "start") for s, wh in zip(starts, sizes_wh, strict=True)]
        g_in = [_check_point(g, wh[1], wh[0], "goal") for g, wh in zip(goals, sizes_wh, strict=True)]
        for s, g in zip(s_in, g_in, strict=True):
            if float(np.hypot(*(g - s))) < MIN_START_GOAL_PX:
                raise InputError(f"start ({s[0]:g}, {s[1]:g}) px and goal are the same point")
        s_model = [_scale_uv(s, wh, (size, size)) for s, wh in zip(s_in, sizes_wh, strict=True)]
        g_model = [_scale_uv(g, wh, (size, size)) for g, wh in zip(g_in, sizes_wh, strict=True)]

        img_t = torch.stack([self._image_tensor(im) for im in rgb])
        ends_t = (
            torch.from_numpy(
                np.stack(
                    [
                        endpoint_blobs((size, size), s, g, cfg.start_sigma_px, cfg.goal_sigma_px)
                        for s, g in zip(s_model, g_model, strict=True)
                    ]
                )
            )
            * 2.0
            - 1.0
        )
        masks = self._sample(img_t, ends_t)  # (Q, K, 3, S, S)
        elapsed_ms = (time.perf_counter() - t0) * 1000.0

        plans = []
        for i in range(len(rgb)):
            t1 = time.perf_counter()
            probs = [
                probability_from_x0(m[TRAJECTORY_CHANNEL].numpy(), self.extraction.eps) for m in masks[i]
            ]
            cands: list[ExtractedPath] = [
                extract_path(p, s_model[i], g_model[i], self.extraction) for p in probs
            ]
            best = select_best(cands)
            plans.append(
                self._to_plan(
                    cands,
                    best,
                    probs[best],
                    sizes_wh[i],
                    s_in[i],
                    g_in[i],
                    elapsed_ms / len(rgb) + (time.perf_counter() - t1) * 1000.0,
                )
            )
        return plans

    def _image_tensor(self, rgb: np.ndarray) -> torch.Tensor:
        size = self.model.config.sample_size
        if rgb.shape[:2] != (size, size):
            rgb = np.asarray(Image.fromarray(rgb).resize((size, size), Image.Resampling.BILINEAR))
        return torch.from_numpy(rgb.astype(np.float32) / 127.5 - 1.0).permute(2, 0, 1)

    def _sample(self, images: torch.Tensor, endpoints: torch.Tensor) -> torch.Tensor:
        generator = torch.Generator().manual_seed(self.sampler.seed)
        per_chunk = max(1, self.sampler.max_batch_size // self.sampler.num_candidates)
        chunks = [
            sample_masks(
                self.model, images[i : i + per_chunk], endpoints[i : i + per_chunk], self.sampler, generator
            )
            for i in range(0, len(images), per_chunk)
        ]
        return torch.cat(chunks)

    def _to_plan(
        self,
        cands: list[ExtractedPath],
        best: int,
        prob: np.ndarray,
        size_wh: tuple[int, int],
        start: np.ndarray,
        goal: np.ndarray,
        inference_ms: float,
    ) -> Plan:
        size = self.model.config.sample_size
        chosen = cands[best]
        path = _scale_uv(chosen.path_px, (size, size), size_wh)
        path[0], path[-1] = start, goal
        if size_wh != (size, size):
            prob = np.asarray(
                Image.fromarray(prob.astype(np.float32)).resize(size_wh, Image.Resampling.BILINEAR)
            )
        path_m = (
            None if self.pixels_to_metres is None else np.asarray(self.pixels_to_metres(path), dtype=float)
        )
        info = {
            "num_steps": self.sampler.num_steps,
            "num_candidates": self.sampler.num_candidates,
            "scheduler": scheduler_name(self.sampler),
            "seed": self.sampler.seed,
            "selected_candidate": best,
            "candidate_scores": [round(c.score, 6) for c in cands],
            "model_size_px": size,
            "path_length_model_px": round(chosen.length_px, 4),
        }
        return Plan(
            path_px=path,
            path_m=path_m,
            planner=self.name,
            inference_ms=float(inference_ms),
            confidence=float(np.clip(chosen.mean_p, 0.0, 1.0)),
            probability=np.clip(prob, 0.0, 1.0).astype(np.float32),
            info=info,
        )
