"""Training of the obstacle detector on synthetic renders: seeded, checkpointed, exactly resumable.

Every batch is a pure function of ``(seed, step)`` (see :mod:`detector_data`), and the network's initial
weights of ``seed``; a run killed at any point and started again with the same settings resumes from
``out_dir/last`` and follows the same trajectory as an unbroken run. Losses are the CenterNet focal loss on
the centre heatmaps plus an L1 loss on the sub-cell offsets.

``out_dir`` holds ``last/`` (``model/`` checkpoint, ``optimizer.safetensors``, ``training_state.json``),
``final/`` (the inference checkpoint), ``metrics.csv`` (one row per ``log_every_steps``) and ``eval.csv``
(held-out F1 and position error every ``eval_every_steps``). Training stops at ``steps``, after
``max_wall_s`` seconds, or as soon as a held-out evaluation meets ``stop_f1`` and ``stop_error_m`` (the stop
targets may change on resumption: a run that stopped early continues when they no longer hold).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as nnf
from tqdm.auto import tqdm

from impedance_diffusion.atomic_io import recover_dir, replace_dir_atomic
from impedance_diffusion.checkpoint_io import copy_matching_tensors
from impedance_diffusion.errors import ConfigError, field_error
from impedance_diffusion.perception.detector_data import (
    DetectorDataConfig,
    batch_rng,
    encode_targets,
    render_sample,
)
from impedance_diffusion.perception.detector_eval import DetectorEvalConfig, evaluate_detector
from impedance_diffusion.perception.detector_model import DecodeConfig, DetectorConfig, ObstacleDetector
from impedance_diffusion.perception.embedded import EmbeddedReader
from impedance_diffusion.scenes.photoreal import PHOTOREAL_CLASSES
from impedance_diffusion.training.csv_log import append_csv, prepare_csv
from impedance_diffusion.training.state_io import load_training_state, save_training_state
from impedance_diffusion.validation import (
    DictConfigMixin,
    check_bool,
    check_fields,
    check_instance,
    check_int,
    check_non_negative,
    check_optional,
    check_positive,
    check_range,
    set_checked,
)

logger = logging.getLogger(__name__)

STATE_TYPE = "impedance_diffusion.detector_training_state"
STATE_VERSION = 1
METRICS_FIELDS = ("step", "loss", "heat_loss", "offset_loss", "lr", "elapsed_s")
EVAL_FIELDS = ("step", "f1", "precision", "recall", "mean_position_error_m", "max_position_error_m")
# Settings that may change between an interrupted run and its resumption without changing the trajectory.
RESUME_FREE_FIELDS = frozenset(
    {
        "checkpoint_every_steps",
        "log_every_steps",
        "progress",
        "max_wall_s",
        "eval_every_steps",
        "eval_images",
        "eval_seed",
        "stop_f1",
        "stop_error_m",
        "photoreal_eval_dir",
        "photoreal_eval_images",
    }
)
PHOTOREAL_EVAL_FIELDS = (
    "step",
    "f1",
    "precision",
    "recall",
    "mean_position_error_m",
    "unknown_f1",
    "human_f1",
)


@dataclass(frozen=True)
class DetectorTrainConfig(DictConfigMixin):
    """One training run of the detector (the network's hyperparameters live in :class:`DetectorConfig`).

    Attributes:
        steps: optimizer steps (also the length of the cosine schedule).
        batch_size: images per step.
        views_per_render: each render enters the batch in this many distinct flips/rotations (exact for
            top views; saves rendering time).
        learning_rate: peak AdamW learning rate.
        weight_decay: AdamW decoupled weight decay.
        warmup_steps: linear warmup steps.
        grad_clip_norm: global gradient-norm clip; 0 disables.
        offset_weight: weight of the offset L1 loss.
        sigma_scale: heatmap spread per bounding radius (sigma = scale x radius / stride, cells).
        min_sigma_cells: smallest heatmap spread, cells.
        seed: seeds the initial weights and every batch.
        checkpoint_every_steps: write ``out_dir/last`` every this many steps.
        log_every_steps: append a row to ``metrics.csv`` every this many steps.
        eval_every_steps: held-out evaluation every this many steps (0: only at the end).
        eval_images: images of that evaluation.
        eval_seed: seed of the held-out images (never a training seed).
        stop_f1: stop once the held-out F1 reaches this (with ``stop_error_m``); None never stops early.
        stop_error_m: the mean position error that must also be met, metres.
        max_wall_s: stop (after a checkpoint) once this much wall time has passed in this process.
        progress: show a progress bar.
        data: how training images are rendered.
        decode: decoding defaults saved with the checkpoint.
        photoreal_dir: a photoreal split (``data generate --kind photoreal``) whose rectified frames join the
            renders; the model's classes must then be :data:`~impedance_diffusion.scenes.photoreal.PHOTOREAL_CLASSES`.
        photoreal_fraction: share of each batch's renders drawn from ``photoreal_dir``.
        photoreal_eval_dir: held-out photoreal split evaluated with each held-out evaluation
            (``photoreal_eval.csv``).
        photoreal_eval_images: frames of that split evaluated.
        init_from: checkpoint folder whose tensors (same name and shape) initialise the network.
        class_loss_weights: ``(class name, weight)`` pairs scaling that class's heatmap loss (e.g. ``human``
            to trade a few false people for fewer missed ones); classes not named weigh 1.
    """

    steps: int = 2200
    batch_size: int = 16
    views_per_render: int = 2
    learning_rate: float = 3e-3
    weight_decay: float = 1e-4
    warmup_steps: int = 100
    grad_clip_norm: float = 5.0
    offset_weight: float = 1.0
    sigma_scale: float = 1.0 / 3.0
    min_sigma_cells: float = 0.7
    seed: int = 0
    checkpoint_every_steps: int = 200
    log_every_steps: int = 10
    eval_every_steps: int = 250
    eval_images: int = 200
    eval_seed: int = 7_000_001
    stop_f1: float | None = 0.99
    stop_error_m: float = 0.04
    max_wall_s: float | None = None
    progress: bool = True
    data: DetectorDataConfig = field(default_factory=DetectorDataConfig)
    decode: DecodeConfig = field(default_factory=DecodeConfig)
    photoreal_dir: str | None = None
    photoreal_fraction: float = 0.0
    photoreal_eval_dir: str | None = None
    photoreal_eval_images: int = 200
    init_from: str | None = None
    class_loss_weights: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        src = "DetectorTrainConfig"
        weights = tuple((str(n), float(w)) for n, w in self.class_loss_weights)
        for name, weight in weights:
            if not (math.isfinite(weight) and 0.0 < weight <= 100.0):
                raise field_error(src, "class_loss_weights", (name, weight), "a weight must be in (0, 100]")
        set_checked(self, "class_loss_weights", weights)
        check_range(src, "photoreal_fraction", self.photoreal_fraction, 0.0, 1.0)
        if self.photoreal_fraction > 0 and not self.photoreal_dir:
            raise field_error(src, "photoreal_dir", self.photoreal_dir, "needed when photoreal_fraction > 0")
        check_int(src, "photoreal_eval_images", self.photoreal_eval_images, 1)
        counts = ("steps", "batch_size", "views_per_render", "checkpoint_every_steps", "log_every_steps")
        check_fields(self, check_int, (*counts, "eval_images"), 1)
        check_fields(self, check_int, ("warmup_steps", "eval_every_steps", "seed", "eval_seed"), 0)
        if self.views_per_render > 8:
            raise field_error(
                src, "views_per_render", self.views_per_render, "a top view has only 8 flips/rotations"
            )
        if self.batch_size % self.views_per_render:
            raise field_error(src, "batch_size", self.batch_size, "must be a multiple of views_per_render")
        check_fields(self, check_positive, ("learning_rate", "sigma_scale", "min_sigma_cells"))
        check_fields(
            self, check_non_negative, ("weight_decay", "grad_clip_norm", "offset_weight", "stop_error_m")
        )
        stop_f1 = check_optional(check_range, src, "stop_f1", self.stop_f1, 0.0, 1.0, low_open=True)
        set_checked(self, "stop_f1", stop_f1)
        set_checked(self, "max_wall_s", check_optional(check_positive, src, "max_wall_s", self.max_wall_s))
        check_bool(src, "progress", self.progress)
        check_fields(self, check_instance, ("data",), DetectorDataConfig)
        check_fields(self, check_instance, ("decode",), DecodeConfig)


@dataclass(frozen=True)
class DetectorTrainResult:
    """Outcome of :func:`train_detector`.

    Attributes:
        final_dir: the inference checkpoint (``out_dir/final``).
        global_step: optimizer steps done in total.
        stopped_early: whether a held-out evaluation met the targets before ``steps``.
        last_eval: the last held-out evaluation (``eval.csv`` row), or None.
        last_loss: the last logged training loss.
    """

    final_dir: Path
    global_step: int
    stopped_early: bool
    last_eval: dict[str, float] | None
    last_loss: float


# --- losses -----------------------------------------------------------------------------------------


def focal_loss(
    logits: torch.Tensor,
    target: torch.Tensor,
    alpha: float = 2.0,
    beta: float = 4.0,
    class_weights: torch.Tensor | None = None,
) -> torch.Tensor:
    """CenterNet's penalty-reduced focal loss, summed and divided by the number of centres (cells == 1).

    Args:
        logits, target: (B, C, H, W) heatmap logits and targets.
        class_weights: (C,) weight of each class channel's terms (None: all 1).
    """
    pos = target >= 1.0
    log_p, log_not_p = nnf.logsigmoid(logits), nnf.logsigmoid(-logits)
    p = torch.sigmoid(logits)
    pos_terms = -log_p * (1 - p) ** alpha
    neg_terms = -log_not_p * p**alpha * (1 - target) ** beta
    if class_weights is not None:
        w = class_weights.to(logits.dtype).view(1, -1, 1, 1)
        pos_terms, neg_terms = pos_terms * w, neg_terms * w
    return (pos_terms[pos].sum() + neg_terms[~pos].sum()) / pos.sum().clamp(min=1)


def offset_loss(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean L1 offset error over the supervised cells."""
    return (nnf.l1_loss(pred, target, reduction="none") * mask).sum() / (2 * mask.sum()).clamp(min=1)


# --- batches ----------------------------------------------------------------------------------------


def _dihedral(image: np.ndarray, centres_px: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """One of the 8 flips/rotations of a square image (k in 0..7) and its pixel centres."""
    size = image.shape[0]
    uv = centres_px.copy()
    if k & 4:
        image, uv = image.transpose(1, 0, 2), uv[:, ::-1].copy()
    if k & 1:
        image, uv[:, 0] = image[:, ::-1], size - 1 - uv[:, 0]
    if k & 2:
        image, uv[:, 1] = image[::-1], size - 1 - uv[:, 1]
    return np.ascontiguousarray(image), uv


def training_batch(
    config: DetectorTrainConfig, model_config: DetectorConfig, step: int
) -> dict[str, torch.Tensor]:
    """The batch of optimizer step ``step``: renders, their flip/rotation views and the encoded targets.

    The views keep the render's ``camera`` untransformed; only their pixels and pixel centres are used.
    """
    rng = batch_rng(config.seed, step)
    photoreal = (
        photoreal_samples(config.photoreal_dir, config.data.image_size_px)
        if config.photoreal_fraction
        else []
    )
    samples = []
    for _ in range(config.batch_size // config.views_per_render):
        if photoreal and rng.random() < config.photoreal_fraction:
            sample = photoreal[int(rng.integers(len(photoreal)))]
        else:
            sample = render_sample(rng, config.data)
        for k in rng.permutation(8)[: config.views_per_render]:
            image, uv = _dihedral(sample.image, sample.centres_px, int(k))
            samples.append(dataclasses.replace(sample, image=image, centres_px=uv))
    return encode_targets(
        samples,
        model_config.num_classes,
        model_config.output_stride,
        config.sigma_scale,
        config.min_sigma_cells,
    )


def _class_weight_tensor(config: DetectorTrainConfig, model_config: DetectorConfig) -> torch.Tensor | None:
    """(C,) heatmap loss weight per class of the model, or None when no class is weighted."""
    if not config.class_loss_weights:
        return None
    names = tuple(model_config.class_names)
    weights = torch.ones(len(names))
    for name, weight in config.class_loss_weights:
        if name not in names:
            raise field_error(
                "DetectorTrainConfig", "class_loss_weights", name, f"must name one of {list(names)}"
            )
        weights[names.index(name)] = weight
    return weights


_PHOTOREAL_CACHE: dict[tuple[str, int, int | None], list] = {}


def photoreal_samples(split_dir: str | None, image_size_px: int, limit: int | None = None) -> list:
    """The rectified frames of a photoreal split (loaded once per process)."""
    if not split_dir:
        return []
    key = (str(split_dir), image_size_px, limit)
    if key not in _PHOTOREAL_CACHE:
        from impedance_diffusion.perception.photoreal_detector_data import load_photoreal_samples

        _PHOTOREAL_CACHE[key] = load_photoreal_samples(split_dir, image_size_px, limit)
        if not _PHOTOREAL_CACHE[key]:
            raise ConfigError(f"photoreal_dir {split_dir}: holds no rendered frames")
    return _PHOTOREAL_CACHE[key]


def _initial_model(config: DetectorTrainConfig, model_config: DetectorConfig) -> ObstacleDetector:
    model = ObstacleDetector.from_config(model_config, seed=config.seed)
    if config.init_from:
        copied = copy_matching_tensors(model, ObstacleDetector.from_pretrained(config.init_from).state_dict())
        logger.info(
            "initialised %d of %d tensors from %s", len(copied), len(model.state_dict()), config.init_from
        )
    return model


def _lr_at(config: DetectorTrainConfig, step: int) -> float:
    if step < config.warmup_steps:
        return config.learning_rate * (step + 1) / config.warmup_steps
    span = max(config.steps - config.warmup_steps, 1)
    return (
        config.learning_rate * 0.5 * (1 + math.cos(math.pi * min((step - config.warmup_steps) / span, 1.0)))
    )


# --- checkpoints ------------------------------------------------------------------------------------


def _save_last(
    folder: Path, model: ObstacleDetector, optimizer: torch.optim.Optimizer, state: dict, decode: DecodeConfig
) -> None:
    model.save_pretrained(folder / "model", decode=decode, extra={"global_step": state["global_step"]})
    save_training_state(folder, optimizer, state)


def _check_resumable(state: dict, run: DetectorTrainConfig, model_config: DetectorConfig) -> None:
    saved, now = state["run"], run.to_dict()
    defaults = DetectorTrainConfig().to_dict()
    for key in sorted(set(saved) | set(now)):
        if key not in saved and now.get(key) == defaults.get(key):
            continue  # a setting added after the run started, left at its default
        if key not in RESUME_FREE_FIELDS and saved.get(key) != now.get(key):
            raise ConfigError(
                f"cannot resume: run setting '{key}' was {saved.get(key)!r}, now {now.get(key)!r} "
                "(use another out_dir or the same settings)"
            )
    if state["model"] != json.loads(json.dumps(model_config.to_dict())):
        raise ConfigError("cannot resume: the model configuration differs from the checkpoint's")


# --- the loop ---------------------------------------------------------------------------------------


def _evaluate(model: ObstacleDetector, config: DetectorTrainConfig, step: int, out: Path) -> dict[str, float]:
    model.eval()
    reader = EmbeddedReader(model, config.decode)
    result = evaluate_detector(
        reader, DetectorEvalConfig(num_images=config.eval_images, seed=config.eval_seed, data=config.data)
    )
    if config.photoreal_eval_dir:
        from impedance_diffusion.perception.photoreal_detector_data import evaluate_on_samples

        frames = photoreal_samples(
            config.photoreal_eval_dir, config.data.image_size_px, config.photoreal_eval_images
        )
        held = evaluate_on_samples(reader, frames)
        row = {
            "step": step,
            "f1": round(held.f1, 5),
            "precision": round(held.precision, 5),
            "recall": round(held.recall, 5),
            "mean_position_error_m": round(held.mean_position_error_m, 5),
            "unknown_f1": round(held.per_class_f1.get("unknown", float("nan")), 5),
            "human_f1": round(held.per_class_f1.get("human", float("nan")), 5),
        }
        append_csv(out / "photoreal_eval.csv", PHOTOREAL_EVAL_FIELDS, row)
        logger.info("step %d: held-out photoreal %s", step, row)
    model.train()
    return {
        "step": step,
        "f1": round(result.f1, 5),
        "precision": round(result.precision, 5),
        "recall": round(result.recall, 5),
        "mean_position_error_m": round(result.mean_position_error_m, 5),
        "max_position_error_m": round(result.max_position_error_m, 5),
    }


def _targets_met(row: dict[str, float], config: DetectorTrainConfig) -> bool:
    return (
        config.stop_f1 is not None
        and row["f1"] >= config.stop_f1
        and row["mean_position_error_m"] <= config.stop_error_m
    )


def train_detector(
    out_dir: str | os.PathLike,
    config: DetectorTrainConfig | None = None,
    model_config: DetectorConfig | None = None,
    extra: dict[str, Any] | None = None,
) -> DetectorTrainResult:
    """Train (or resume training) the detector; see the module docstring for the folder layout.

    Args:
        out_dir: run folder; an existing ``out_dir/last`` is resumed (same settings required).
        config: run settings.
        model_config: network hyperparameters.
        extra: JSON-serialisable metadata stored in the final checkpoint (e.g. the command line).

    Raises:
        ConfigError: resuming with different settings.
        CheckpointError: an unreadable ``out_dir/last``.
    """
    config = config or DetectorTrainConfig()
    model_config = model_config or DetectorConfig(image_size_px=config.data.image_size_px)
    if model_config.image_size_px != config.data.image_size_px:
        raise field_error(
            "DetectorTrainConfig",
            "data.image_size_px",
            config.data.image_size_px,
            f"must equal the model's image_size_px {model_config.image_size_px}",
        )
    if config.photoreal_dir and tuple(model_config.class_names) != PHOTOREAL_CLASSES:
        raise field_error(
            "DetectorConfig",
            "class_names",
            model_config.class_names,
            f"must be {list(PHOTOREAL_CLASSES)} to train on photoreal frames",
        )
    class_weights = _class_weight_tensor(config, model_config)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    last = out / "last"
    recover_dir(last)
    model = _initial_model(config, model_config)
    optimizer = torch.optim.AdamW(
        model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay
    )
    step, stopped, last_eval = 0, False, None
    if last.is_dir():
        state = load_training_state(
            last,
            optimizer,
            STATE_TYPE,
            STATE_VERSION,
            lambda saved: _check_resumable(saved, config, model_config),
        )
        model.load_state_dict(ObstacleDetector.from_pretrained(last / "model").state_dict())
        step, last_eval = state["global_step"], state["last_eval"]
        # an early stop holds only while the (resume-free) stop targets still accept the last evaluation
        stopped = bool(state["stopped_early"]) and last_eval is not None and _targets_met(last_eval, config)
        logger.info("resuming %s at step %d", out, step)
    prepare_csv(out / "metrics.csv", METRICS_FIELDS, step)
    prepare_csv(out / "eval.csv", EVAL_FIELDS, step)
    if config.photoreal_eval_dir:
        prepare_csv(out / "photoreal_eval.csv", PHOTOREAL_EVAL_FIELDS, step)
    model.train()
    start, loss_value = time.perf_counter(), float("nan")
    bar = tqdm(total=config.steps, initial=step, disable=not config.progress, desc="detector")

    def checkpoint() -> None:
        state = {
            "type": STATE_TYPE,
            "format_version": STATE_VERSION,
            "global_step": step,
            "stopped_early": stopped,
            "last_eval": last_eval,
            "run": config.to_dict(),
            "model": model_config.to_dict(),
        }
        replace_dir_atomic(last, lambda tmp: _save_last(tmp, model, optimizer, state, config.decode))

    while step < config.steps and not stopped:
        batch = training_batch(config, model_config, step)
        for group in optimizer.param_groups:
            group["lr"] = _lr_at(config, step)
        heat_logits, offsets = model(batch["images"])
        heat_loss = focal_loss(heat_logits, batch["heat"], class_weights=class_weights)
        off_loss = offset_loss(offsets, batch["offset"], batch["offset_mask"])
        loss = heat_loss + config.offset_weight * off_loss
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if config.grad_clip_norm > 0:
            torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip_norm)
        optimizer.step()
        step += 1
        bar.update(1)
        loss_value = float(loss.detach())
        if not math.isfinite(loss_value):
            raise FloatingPointError(f"the detector loss became {loss_value} at step {step}")
        if step % config.log_every_steps == 0:
            append_csv(
                out / "metrics.csv",
                METRICS_FIELDS,
                {
                    "step": step,
                    "loss": round(loss_value, 6),
                    "heat_loss": round(float(heat_loss.detach()), 6),
                    "offset_loss": round(float(off_loss.detach()), 6),
                    "lr": f"{optimizer.param_groups[0]['lr']:.6g}",
                    "elapsed_s": round(time.perf_counter() - start, 2),
                },
            )
            bar.set_postfix(loss=f"{loss_value:.4f}")
        if config.eval_every_steps and step % config.eval_every_steps == 0:
            last_eval = _evaluate(model, config, step, out)
            append_csv(out / "eval.csv", EVAL_FIELDS, last_eval)
            logger.info("step %d: held-out %s", step, last_eval)
            stopped = _targets_met(last_eval, config)
        out_of_time = config.max_wall_s is not None and time.perf_counter() - start >= config.max_wall_s
        if step % config.checkpoint_every_steps == 0 or stopped or step == config.steps or out_of_time:
            checkpoint()
        if out_of_time and step < config.steps and not stopped:
            logger.info("wall-time limit reached at step %d; run again to resume", step)
            break
    bar.close()
    if (step >= config.steps or stopped) and (last_eval is None or last_eval["step"] != step):
        last_eval = _evaluate(model, config, step, out)
        append_csv(out / "eval.csv", EVAL_FIELDS, last_eval)
        checkpoint()
    model.eval()
    meta = {
        "global_step": step,
        "stopped_early": stopped,
        "held_out_eval": last_eval,
        "run": config.to_dict(),
        **(extra or {}),
    }
    final = out / "final"
    replace_dir_atomic(final, lambda tmp: model.save_pretrained(tmp, decode=config.decode, extra=meta))
    return DetectorTrainResult(final, step, stopped, last_eval, loss_value)
