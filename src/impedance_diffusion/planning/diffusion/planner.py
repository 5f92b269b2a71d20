"""DiffusionPlanner: the top-view diffusion planner behind the ``Planner`` protocol (``planning.base``).

Image (any size) -> resized to the model's grid -> K candidate masks denoised in one batch with start/goal
inpainting -> a path extracted from each -> the best kept -> scaled back to the input's pixels.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import replace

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
from impedance_diffusion.planning.diffusion.model import (
    TopViewDiffusionModel,
    read_checkpoint_config,
    sampler_defaults,
)
from impedance_diffusion.planning.diffusion.runtime import (
    RuntimeConfig,
    cached_onnx_denoiser,
    checkpoint_key,
    prepare_runtime,
)
from impedance_diffusion.planning.diffusion.sampler import (
    candidate_generators,
    make_scheduler,
    sample_masks,
    scheduler_name,
)
from impedance_diffusion.planning.seeding import stable_seed
from impedance_diffusion.planning.validity import (
    PlanValidity,
    ValidityConfig,
    calibrated_confidence,
    judge,
    release_endpoints,
    route_min_probability,
)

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


#: Start and goal are rounded to this many decimals of a model pixel in :func:`query_key`.
KEY_DECIMALS = 2


def query_key(start_model_px: np.ndarray, goal_model_px: np.ndarray) -> int:
    """The sampling key of a query: a stable digest of its start and goal in model pixels, rounded to
    :data:`KEY_DECIMALS` decimals (the same pixels reached from any input resolution give the same key)."""
    ends = np.round(np.concatenate([start_model_px, goal_model_px]).astype(np.float64), KEY_DECIMALS) + 0.0
    return stable_seed(ends)


class DiffusionPlanner:
    """Top-view diffusion planner (the paper's Diffusion Planner 1, with spatial conditioning).

    Args:
        model: trained denoiser.
        sampler: sampler settings (the checkpoint's defaults when loaded with ``from_pretrained``).
        extraction: probability map -> path settings.
        pixels_to_metres: optional callable mapping (N, 2) input-image pixels ``(u, v)`` to (N, 2) metres
            ``(x, y)``; when given, ``Plan.path_m`` is filled.
        validity: how candidates are judged, the candidate budget and the fallback (defaults when None).
        runtime: threads and inference backend (:mod:`~impedance_diffusion.planning.diffusion.runtime`);
            None: the torch model as it is, torch's thread setting untouched.

    Seeding: every query is keyed by its start and goal in the model's pixels (:func:`query_key`), and
    candidate ``j`` draws its noise from a generator seeded by ``(sampler.seed, key, j)``: a query plans the
    same alone, in a batch, at any batch position, and from ``impdiff plan`` on the same image and pixels.
    The image is not part of the key: the same scene seen at another resolution (a rectified view that
    differs by a grey level here and there) draws the same noise, so its plan differs only as much as the
    network's input does.
    """

    name = "diffusion"
    accepts_occupancy = True

    def __init__(
        self,
        model: TopViewDiffusionModel,
        sampler: SamplerConfig | None = None,
        extraction: ExtractionConfig | None = None,
        pixels_to_metres: PixelsToMetres | None = None,
        validity: ValidityConfig | None = None,
        runtime: RuntimeConfig | None = None,
    ) -> None:
        self.model = model.eval()
        self.sampler = sampler or SamplerConfig()
        self.extraction = extraction or ExtractionConfig()
        self.pixels_to_metres = pixels_to_metres
        self.validity = validity or ValidityConfig()
        make_scheduler(model.config, self.sampler)  # fail now on steps > T
        make_scheduler(model.config, self.sampler.for_retries())
        self.runtime: RuntimeConfig | None = None
        self._denoiser: torch.nn.Module = self.model
        if runtime is not None:
            self.use_runtime(runtime)

    def use_runtime(self, runtime: RuntimeConfig, cache_key: str | None = None) -> None:
        """Run the network as ``runtime`` says from now on (threads, torch or ONNX Runtime backend).

        ``cache_key`` names the ONNX export in the cache (see :func:`runtime.onnx_denoiser`).
        """
        self.runtime = runtime
        self._denoiser = prepare_runtime(self.model, runtime, cache_key)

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
        runtime: RuntimeConfig | None = None,
        kind: str = "topview",
    ) -> DiffusionPlanner:
        """Load a checkpoint folder; ``sampler=None`` uses the sampler defaults stored in it.

        With a ``runtime`` on ONNX Runtime whose export of this folder is cached (and verifies), the torch
        network is not built at all (``model`` is then the ONNX Runtime denoiser): the fast start of repeated
        processes. The folder is checked either way (``config.json``, its ``kind``, ``unet/config.json``).

        Args:
            kind: the checkpoint kind this planner needs: ``"topview"``, or ``"fpv"`` for the FPV planners'
                legs.

        Raises:
            CheckpointError: missing / corrupt / wrong-type checkpoint, or one of another kind.
        """
        read_checkpoint_config(path, kind)  # the kind first: a wrong one is named before anything else
        sampler = sampler or sampler_defaults(path)
        if runtime is not None:
            cached = cached_onnx_denoiser(path, runtime, kind)
            if cached is not None:
                return cls(cached, sampler, extraction, pixels_to_metres, runtime=runtime)
        model = TopViewDiffusionModel.from_pretrained(path, device=device, kind=kind)
        planner = cls(model, sampler, extraction, pixels_to_metres)
        if runtime is not None:
            planner.use_runtime(runtime, checkpoint_key(path))
        return planner

    def plan(
        self,
        image: np.ndarray,
        start_px: tuple[float, float],
        goal_px: tuple[float, float],
        *,
        occupancy: np.ndarray | None = None,
        route_occupancy: np.ndarray | None = None,
    ) -> Plan:
        """Plan on one image; see :meth:`plan_batch` (``plan(x, s, g) == plan_batch([x], [s], [g])[0]``)."""
        return self.plan_batch(
            [image], [start_px], [goal_px], occupancies=[occupancy], route_occupancies=[route_occupancy]
        )[0]

    def plan_batch(
        self,
        images: Sequence[np.ndarray],
        starts: Sequence[tuple[float, float]],
        goals: Sequence[tuple[float, float]],
        occupancies: Sequence[np.ndarray | None] | None = None,
        route_occupancies: Sequence[np.ndarray | None] | None = None,
    ) -> list[Plan]:
        """Plan several queries, batching queries x candidates through the network.

        Each candidate is judged (:func:`~impedance_diffusion.planning.validity.judge`): the minimum path
        probability along its route and, where the query has an occupancy estimate, an exact segment-cell
        collision check. The best-scoring valid candidate is kept; while a query has none, further rounds of
        ``num_candidates`` are sampled up to ``validity.max_candidates``. With none valid the plan carries
        ``valid=False`` and a ``failure_reason`` (or, with ``validity.fallback="astar"`` and an occupancy, is
        A* on that occupancy, labelled ``planner="astar"``, ``info["fallback"]="astar"``).

        Args:
            images: Q images (H, W, 3) uint8 of any size (greyscale, RGBA, 16-bit and float in [0, 1]
                are converted).
            starts: Q start points ``(u, v)`` in input-image pixels.
            goals: Q goal points ``(u, v)`` in input-image pixels.
            occupancies: optional Q occupancy estimates, each None or (H, W) bool at the input image's
                resolution (True = blocked, inflated by the clearance the path needs). A start or goal in a
                blocked cell near free ones gets the shortest way out (:func:`validity.release_endpoints`).
            route_occupancies: optional Q estimates like ``occupancies`` without the person margin (people
                inflated like every other obstacle). Where given, a candidate's route is found on it and its
                probability judged there (did the model find a way?), and its path is then repaired onto
                ``occupancies`` (rerouted over ``-log p`` round the people's margin) and collision-checked
                there: a plan that grazes a person is pushed out and re-checked, never flown.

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
        occupancies = [None] * len(images) if occupancies is None else list(occupancies)
        routes = [None] * len(images) if route_occupancies is None else list(route_occupancies)
        if not (len(occupancies) == len(routes) == len(images)):
            raise InputError(
                f"got {len(images)} images, {len(occupancies)} occupancy grids and {len(routes)} route grids"
            )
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
        occ = [_check_occupancy(o, wh) for o, wh in zip(occupancies, sizes_wh, strict=True)]
        keys = [query_key(s, g) for s, g in zip(s_model, g_model, strict=True)]
        occ_model = [
            None if o is None else release_endpoints(_model_grid_occupancy(o, size), np.stack([s, g]))
            for o, s, g in zip(occ, s_model, g_model, strict=True)
        ]
        occ = [
            None if o is None else release_endpoints(o, np.stack([s, g]))
            for o, s, g in zip(occ, s_in, g_in, strict=True)
        ]
        route_in = [_check_occupancy(r, wh) for r, wh in zip(routes, sizes_wh, strict=True)]
        route_model = [
            None if r is None else release_endpoints(_model_grid_occupancy(r, size), np.stack([s, g]))
            for r, s, g in zip(route_in, s_model, g_model, strict=True)
        ]
        q = len(rgb)
        cands: list[list[ExtractedPath]] = [[] for _ in range(q)]
        probs: list[list[np.ndarray]] = [[] for _ in range(q)]
        verdicts: list[list[PlanValidity]] = [[] for _ in range(q)]
        budget = max(self.validity.max_candidates, self.sampler.num_candidates)
        pending, first = list(range(q)), 0
        while pending:
            count = min(self.sampler.num_candidates, budget - first)
            masks = self._sample(img_t[pending], ends_t[pending], [keys[i] for i in pending], first, count)
            for row, i in enumerate(pending):
                for m in masks[row]:
                    p = probability_from_x0(m[TRAJECTORY_CHANNEL].numpy(), self.extraction.eps)
                    c = extract_path(p, s_model[i], g_model[i], self.extraction, occ_model[i])
                    way = c
                    if route_model[i] is not None:  # the model's way, judged without the person margin
                        way = extract_path(p, s_model[i], g_model[i], self.extraction, route_model[i])
                    path_in = _scale_uv(c.path_px, (size, size), sizes_wh[i])
                    path_in[0], path_in[-1] = s_in[i], g_in[i]
                    cands[i].append(c)
                    probs[i].append(p)
                    verdicts[i].append(
                        judge(path_in, route_min_probability(p, way.route_px), occ[i], self.validity)
                    )
            first += count
            pending = [i for i in pending if not any(v.valid for v in verdicts[i]) and first < budget]
        elapsed_ms = (time.perf_counter() - t0) * 1000.0

        plans = []
        for i in range(q):
            valid = [j for j, v in enumerate(verdicts[i]) if v.valid]
            pool = valid or list(range(len(cands[i])))
            best = pool[select_best([cands[i][j] for j in pool])]
            plan = self._to_plan(
                cands[i], best, probs[i][best], sizes_wh[i], s_in[i], g_in[i], elapsed_ms / q
            )
            plan = _with_validity(plan, verdicts[i], best, keys[i])
            if not plan.valid and self.validity.fallback == "astar" and occ[i] is not None:
                plan = _astar_fallback(plan, occ[i], s_in[i], g_in[i], self.pixels_to_metres)
            plans.append(plan)
        return plans

    def _image_tensor(self, rgb: np.ndarray) -> torch.Tensor:
        size = self.model.config.sample_size
        if rgb.shape[:2] != (size, size):
            rgb = np.asarray(Image.fromarray(rgb).resize((size, size), Image.Resampling.BILINEAR))
        return torch.from_numpy(rgb.astype(np.float32) / 127.5 - 1.0).permute(2, 0, 1)

    def _sample(
        self, images: torch.Tensor, endpoints: torch.Tensor, keys: Sequence[int], first: int, count: int
    ) -> torch.Tensor:
        """(Q, count, 3, S, S) masks: candidates ``first .. first + count - 1`` of each keyed query (the
        first round with ``sampler.num_steps``, later rounds with ``sampler.retry_num_steps``)."""
        base = self.sampler if first == 0 else self.sampler.for_retries()
        sampler = replace(base, num_candidates=count)
        per_chunk = max(1, self.sampler.max_batch_size // count)
        chunks = []
        for i in range(0, len(images), per_chunk):
            generators = [
                g
                for key in keys[i : i + per_chunk]
                for g in candidate_generators(sampler.seed, key, first, count)
            ]
            chunks.append(
                sample_masks(
                    self._denoiser,
                    images[i : i + per_chunk],
                    endpoints[i : i + per_chunk],
                    sampler,
                    generators,
                )
            )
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
            "retry_num_steps": self.sampler.for_retries().num_steps,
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


def _check_occupancy(occupancy: np.ndarray | None, size_wh: tuple[int, int]) -> np.ndarray | None:
    """An occupancy estimate as (H, W) bool matching its image's size, or None."""
    if occupancy is None:
        return None
    occ = np.asarray(occupancy)
    if occ.shape != (size_wh[1], size_wh[0]):
        raise InputError(
            f"occupancy grid of shape {occ.shape} does not match the {size_wh[0]}x{size_wh[1]} image"
        )
    return occ.astype(bool)


def _model_grid_occupancy(occupancy: np.ndarray, size: int) -> np.ndarray:
    """(size, size) bool: a model pixel is blocked when it overlaps a blocked input pixel (conservative)."""
    if occupancy.shape == (size, size):
        return occupancy
    grey = Image.fromarray(occupancy.astype(np.float32)).resize((size, size), Image.Resampling.BOX)
    return np.asarray(grey) > 0.0


def _with_validity(plan: Plan, verdicts: list[PlanValidity], best: int, key: int) -> Plan:
    """``plan`` with the chosen candidate's verdict in ``valid``/``failure_reason``, the verdicts in ``info`` and
    the calibrated confidence (:func:`~impedance_diffusion.planning.validity.calibrated_confidence`; the mean
    route probability moves to ``info["mean_probability"]``)."""
    chosen = verdicts[best]
    reason = None
    if not chosen.valid:
        reason = f"no valid candidate among {len(verdicts)}: {chosen.failure_reason}"
    info = {
        **plan.info,
        "query_key": f"{key:016x}",
        "num_candidates_tried": len(verdicts),
        "candidate_valid": [v.valid for v in verdicts],
        "min_probability": round(chosen.min_probability, 6),
        "collides": chosen.collides,
    }
    info["mean_probability"] = round(plan.confidence, 6)
    confidence = calibrated_confidence(chosen.min_probability)
    return replace(plan, confidence=confidence, valid=chosen.valid, failure_reason=reason, info=info)


def _astar_fallback(
    plan: Plan, occupancy: np.ndarray, start: np.ndarray, goal: np.ndarray, to_m: PixelsToMetres | None
) -> Plan:
    """A* on the occupancy estimate in place of an invalid diffusion plan (labelled ``planner="astar"``)."""
    from impedance_diffusion.planning.astar import AStarPlanner

    try:
        fallback = AStarPlanner().plan_on_grid(occupancy, tuple(start), tuple(goal), to_m)
    except InputError:
        reason = f"{plan.failure_reason}; A* fallback: no path on the occupancy estimate either"
        return replace(plan, failure_reason=reason, info={**plan.info, "fallback": "astar"})
    path_px = np.array(fallback.path_px, dtype=np.float64)
    path_px[0], path_px[-1] = start, goal
    path_m = None if to_m is None else np.asarray(to_m(path_px), dtype=float)
    info = {
        **plan.info,
        **fallback.info,
        "fallback": "astar",
        "diffusion_failure_reason": plan.failure_reason,
    }
    return replace(
        fallback,
        path_px=path_px,
        path_m=path_m,
        inference_ms=plan.inference_ms + fallback.inference_ms,
        info=info,
        valid=True,
        failure_reason=None,
    )
