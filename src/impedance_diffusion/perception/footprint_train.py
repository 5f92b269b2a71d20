"""Training of the footprint segmenter: seeded, checkpointed, exactly resumable.

Every batch is a pure function of ``(seed, step)`` and the photoreal split (see :mod:`footprint_data`); the
network's initial weights are those of ``seed`` (or of ``init_from``). A run killed at any point and started
again with the same settings resumes from ``out_dir/last`` and follows the same trajectory. The loss is the
class-weighted per-pixel cross entropy plus a soft Dice loss on "something stands here" (``1 - p(floor)``),
which keeps small footprints (a pole's 0.1 m base) from being drowned by the floor.

``out_dir`` holds ``last/`` (``model/`` checkpoint, ``optimizer.safetensors``, ``training_state.json``),
``final/`` (the inference checkpoint), ``metrics.csv`` and ``eval.csv`` (held-out scores every
``eval_every_steps``, :func:`evaluate_footprints`).
"""

from __future__ import annotations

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
from scipy import ndimage

from impedance_diffusion.atomic_io import recover_dir, replace_dir_atomic
from impedance_diffusion.checkpoint_io import copy_matching_tensors
from impedance_diffusion.errors import ConfigError
from impedance_diffusion.perception.detector_data import DetectorDataConfig, batch_rng
from impedance_diffusion.perception.footprint_data import footprint_batch, load_photoreal_footprints
from impedance_diffusion.perception.footprint_model import FootprintConfig, FootprintNet, FootprintSegmenter
from impedance_diffusion.training.csv_log import append_csv, prepare_csv
from impedance_diffusion.training.state_io import load_training_state, save_training_state
from impedance_diffusion.validation import (
    DictConfigMixin,
    check_int,
    check_optional,
    check_positive,
    check_range,
    check_str,
)

logger = logging.getLogger(__name__)

STATE_TYPE = "impedance_diffusion.footprint_training_state"
STATE_VERSION = 1
METRICS_FIELDS = ("step", "loss", "ce_loss", "dice_loss", "lr", "elapsed_s")
EVAL_FIELDS = ("step", "occupied_iou", "footprint_recall", "false_floor_share", "class_accuracy")
#: Settings that may change between an interrupted run and its resumption without changing the trajectory.
RESUME_FREE_FIELDS = frozenset(
    {"checkpoint_every_steps", "log_every_steps", "max_wall_s", "eval_every_steps", "eval_dir", "eval_frames"}
)
#: Free floor farther than this from every footprint counts as "free floor" in the evaluation, pixels.
FREE_FLOOR_MARGIN_PX = 2


@dataclass(frozen=True)
class FootprintTrainConfig(DictConfigMixin):
    """Settings of one footprint training run.

    Attributes:
        steps: optimizer steps.
        batch_size: top views per step.
        learning_rate: peak AdamW learning rate (linear warm-up, cosine decay to a tenth).
        weight_decay: AdamW weight decay.
        warmup_steps: linear warm-up steps.
        floor_weight: cross-entropy weight of floor pixels (every obstacle class weighs 1).
        dice_weight: weight of the soft Dice loss on the occupied probability.
        seed: initial weights and every batch.
        photoreal_dir: a photoreal split folder whose frames join the flat-look renders, or None.
        photoreal_fraction: share of photoreal items in a batch.
        init_from: a footprint checkpoint folder to start from (its matching tensors), or None.
        eval_dir: held-out photoreal split scored every ``eval_every_steps``, or None.
        eval_frames: frames of ``eval_dir`` scored.
        checkpoint_every_steps, log_every_steps, eval_every_steps: how often (0: never evaluate).
        max_wall_s: stop (resumably) after this many seconds, or None.
        data: the flat-look renders.
    """

    steps: int = 6000
    batch_size: int = 16
    learning_rate: float = 2e-3
    weight_decay: float = 1e-4
    warmup_steps: int = 200
    floor_weight: float = 0.5
    dice_weight: float = 1.0
    seed: int = 0
    photoreal_dir: str | None = None
    photoreal_fraction: float = 0.7
    init_from: str | None = None
    eval_dir: str | None = None
    eval_frames: int = 100
    checkpoint_every_steps: int = 100
    log_every_steps: int = 20
    eval_every_steps: int = 500
    max_wall_s: float | None = None
    data: DetectorDataConfig = field(default_factory=DetectorDataConfig)

    def __post_init__(self) -> None:
        src = "FootprintTrainConfig"
        for name in ("steps", "batch_size", "checkpoint_every_steps", "log_every_steps", "eval_frames"):
            check_int(src, name, getattr(self, name), 1)
        for name in ("warmup_steps", "seed", "eval_every_steps"):
            check_int(src, name, getattr(self, name), 0)
        for name in ("learning_rate", "floor_weight"):
            check_positive(src, name, getattr(self, name))
        check_range(src, "weight_decay", self.weight_decay, 0.0, 1.0)
        check_range(src, "dice_weight", self.dice_weight, 0.0, 100.0)
        check_range(src, "photoreal_fraction", self.photoreal_fraction, 0.0, 1.0)
        for name in ("photoreal_dir", "init_from", "eval_dir"):
            check_optional(check_str, src, name, getattr(self, name))
        check_optional(check_positive, src, "max_wall_s", self.max_wall_s)


@dataclass(frozen=True)
class FootprintEval:
    """Held-out scores of the segmenter (pixels of the top view; "occupied": p(floor) < 0.5).

    Attributes:
        occupied_iou: intersection over union of the occupied and the true footprint pixels.
        footprint_recall: share of true footprint pixels predicted occupied.
        false_floor_share: share of free floor (farther than :data:`FREE_FLOOR_MARGIN_PX` from every
            footprint) predicted occupied.
        class_accuracy: share of true footprint pixels whose most likely obstacle class is theirs.
    """

    occupied_iou: float
    footprint_recall: float
    false_floor_share: float
    class_accuracy: float

    def row(self, step: int) -> dict[str, Any]:
        return {"step": step, **{k: round(v, 5) for k, v in self.__dict__.items()}}


def evaluate_footprints(
    segmenter: FootprintSegmenter, views: np.ndarray, labels: np.ndarray, batch_size: int = 32
) -> FootprintEval:
    """Score ``segmenter`` on top views (N, S, S, 3) uint8 against their labels (N, S, S)."""
    inter = union = true_px = hit_px = free_px = false_px = class_ok = 0
    for start in range(0, len(views), batch_size):
        maps = segmenter.segment(list(views[start : start + batch_size]))
        for fmap, label in zip(maps, labels[start : start + batch_size], strict=True):
            occupied = fmap.occupied >= 0.5
            truth = label > 0
            free = ~ndimage.binary_dilation(truth, iterations=FREE_FLOOR_MARGIN_PX)
            inter += int(np.count_nonzero(occupied & truth))
            union += int(np.count_nonzero(occupied | truth))
            true_px += int(np.count_nonzero(truth))
            hit_px += int(np.count_nonzero(occupied & truth))
            free_px += int(np.count_nonzero(free))
            false_px += int(np.count_nonzero(occupied & free))
            best = 1 + np.argmax(fmap.probabilities[1:], axis=0)
            class_ok += int(np.count_nonzero(truth & (best == label)))
    return FootprintEval(
        inter / max(union, 1),
        hit_px / max(true_px, 1),
        false_px / max(free_px, 1),
        class_ok / max(true_px, 1),
    )


def footprint_loss(
    logits: torch.Tensor, labels: torch.Tensor, floor_weight: float, dice_weight: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(total, cross_entropy, dice)`` of logits (B, C, S, S) against labels (B, S, S)."""
    weights = torch.ones(logits.shape[1])
    weights[0] = floor_weight
    ce = nnf.cross_entropy(logits, labels, weight=weights)
    occupied = 1.0 - torch.softmax(logits, dim=1)[:, 0]
    truth = (labels > 0).float()
    dims = (1, 2)
    dice = 1.0 - (2 * (occupied * truth).sum(dims) + 1.0) / (occupied.sum(dims) + truth.sum(dims) + 1.0)
    dice = dice.mean()
    return ce + dice_weight * dice, ce, dice


def _lr_at(config: FootprintTrainConfig, step: int) -> float:
    if step < config.warmup_steps:
        return config.learning_rate * (step + 1) / config.warmup_steps
    t = (step - config.warmup_steps) / max(1, config.steps - config.warmup_steps)
    return config.learning_rate * (0.1 + 0.45 * (1 + math.cos(math.pi * min(t, 1.0))))


def _check_resumable(state: dict, run: FootprintTrainConfig, model_config: FootprintConfig) -> None:
    saved, now = state["run"], run.to_dict()
    for key in sorted(set(saved) | set(now)):
        if key not in RESUME_FREE_FIELDS and saved.get(key) != now.get(key):
            raise ConfigError(
                f"cannot resume: run setting '{key}' was {saved.get(key)!r}, now {now.get(key)!r} "
                "(use another out_dir or the same settings)"
            )
    if state["model"] != model_config.to_dict():
        raise ConfigError("cannot resume: the model configuration differs from the checkpoint's")


def _initial_model(config: FootprintTrainConfig, model_config: FootprintConfig) -> FootprintNet:
    model = FootprintNet.from_config(model_config, seed=config.seed)
    if config.init_from:
        copied = copy_matching_tensors(model, FootprintNet.from_pretrained(config.init_from).state_dict())
        logger.info(
            "initialised %d of %d tensors from %s", len(copied), len(model.state_dict()), config.init_from
        )
    return model


def train_footprints(
    out_dir: str | os.PathLike,
    config: FootprintTrainConfig | None = None,
    model_config: FootprintConfig | None = None,
    extra: dict[str, Any] | None = None,
) -> Path:
    """Train (or resume training) the footprint segmenter; returns the ``final`` checkpoint folder.

    Raises:
        ConfigError: resuming with different settings, or a model whose input is not the renders' size.
        CheckpointError: an unreadable ``out_dir/last``.
    """
    config = config or FootprintTrainConfig()
    model_config = model_config or FootprintConfig(image_size_px=config.data.image_size_px)
    size = model_config.image_size_px
    if size != config.data.image_size_px:
        raise ConfigError(
            f"FootprintTrainConfig: field 'data.image_size_px' = {config.data.image_size_px}: "
            f"must equal the model's image_size_px {size}"
        )
    photoreal = load_photoreal_footprints(config.photoreal_dir, size) if config.photoreal_dir else None
    held_out = (
        load_photoreal_footprints(config.eval_dir, size, config.eval_frames) if config.eval_dir else None
    )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    last = out / "last"
    recover_dir(last)
    model = _initial_model(config, model_config)
    optimizer = torch.optim.AdamW(
        model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay
    )
    step, last_eval = 0, None
    if last.is_dir():
        state = load_training_state(
            last, optimizer, STATE_TYPE, STATE_VERSION, lambda s: _check_resumable(s, config, model_config)
        )
        model.load_state_dict(FootprintNet.from_pretrained(last / "model").state_dict())
        step, last_eval = state["global_step"], state["last_eval"]
        logger.info("resuming %s at step %d", out, step)
    prepare_csv(out / "metrics.csv", METRICS_FIELDS, step)
    prepare_csv(out / "eval.csv", EVAL_FIELDS, step)

    def evaluate() -> dict[str, Any] | None:
        if held_out is None:
            return None
        model.eval()
        row = evaluate_footprints(FootprintSegmenter(model), *held_out).row(step)
        model.train()
        append_csv(out / "eval.csv", EVAL_FIELDS, row)
        logger.info("step %d: held-out %s", step, row)
        return row

    def checkpoint() -> None:
        state = {
            "type": STATE_TYPE,
            "format_version": STATE_VERSION,
            "global_step": step,
            "last_eval": last_eval,
            "run": config.to_dict(),
            "model": model_config.to_dict(),
        }

        def write(tmp: Path) -> None:
            model.save_pretrained(tmp / "model", extra={"global_step": step})
            save_training_state(tmp, optimizer, state)

        replace_dir_atomic(last, write)

    model.train()
    start = time.perf_counter()
    while step < config.steps:
        batch = footprint_batch(
            batch_rng(config.seed, step), config.batch_size, photoreal, config.photoreal_fraction, config.data
        )
        for group in optimizer.param_groups:
            group["lr"] = _lr_at(config, step)
        loss, ce, dice = footprint_loss(
            model(batch["images"]), batch["labels"], config.floor_weight, config.dice_weight
        )
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
        optimizer.step()
        step += 1
        value = float(loss.detach())
        if not math.isfinite(value):
            raise FloatingPointError(f"the footprint loss became {value} at step {step}")
        if step % config.log_every_steps == 0:
            row = {
                "step": step,
                "loss": round(value, 6),
                "ce_loss": round(float(ce.detach()), 6),
                "dice_loss": round(float(dice.detach()), 6),
                "lr": f"{optimizer.param_groups[0]['lr']:.6g}",
                "elapsed_s": round(time.perf_counter() - start, 2),
            }
            append_csv(out / "metrics.csv", METRICS_FIELDS, row)
        if config.eval_every_steps and step % config.eval_every_steps == 0:
            last_eval = evaluate()
        out_of_time = config.max_wall_s is not None and time.perf_counter() - start >= config.max_wall_s
        if step % config.checkpoint_every_steps == 0 or step == config.steps or out_of_time:
            checkpoint()
        if out_of_time and step < config.steps:
            logger.info("wall-time limit reached at step %d; run again to resume", step)
            break
    if step >= config.steps and (last_eval is None or last_eval["step"] != step):
        last_eval = evaluate()
        checkpoint()
    model.eval()
    meta = {"global_step": step, "held_out_eval": last_eval, "run": config.to_dict(), **(extra or {})}
    final = out / "final"
    replace_dir_atomic(final, lambda tmp: model.save_pretrained(tmp, extra=meta))
    return final
