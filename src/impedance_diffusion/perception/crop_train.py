"""Training of the crop classifier: seeded, checkpointed, exactly resumable.

The training crops (:func:`~impedance_diffusion.perception.crop_data.load_photoreal_crops`) are a pure function
of the split and the seed; every batch is a pure function of ``(seed, step)``: crops drawn at random, each in
one of its 8 flips / rotations and photometrically jittered (:mod:`footprint_data`). A run killed at any point
and started again with the same settings resumes from ``out_dir/last`` and follows the same trajectory. The loss
is cross entropy with each class weighted by the inverse square root of its share of the crops.

``out_dir`` holds ``last/`` (``model/`` checkpoint, ``optimizer.safetensors``, ``training_state.json``),
``final/`` (the inference checkpoint), ``metrics.csv`` and ``eval.csv`` (held-out accuracy every
``eval_every_steps``).
"""

from __future__ import annotations

import logging
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as nnf

from impedance_diffusion.atomic_io import recover_dir, replace_dir_atomic
from impedance_diffusion.errors import ConfigError
from impedance_diffusion.perception.crop_classifier import CropClassifier, CropClassifierConfig, CropNet
from impedance_diffusion.perception.detector_data import batch_rng
from impedance_diffusion.perception.footprint_data import dihedral, jitter_photometric
from impedance_diffusion.training.csv_log import append_csv, prepare_csv
from impedance_diffusion.training.state_io import load_training_state, save_training_state
from impedance_diffusion.validation import (
    DictConfigMixin,
    check_int,
    check_optional,
    check_positive,
    check_range,
)

logger = logging.getLogger(__name__)

STATE_TYPE = "impedance_diffusion.crop_training_state"
STATE_VERSION = 1
METRICS_FIELDS = ("step", "loss", "lr", "elapsed_s")
EVAL_FIELDS = ("step", "accuracy", "balanced_accuracy")
#: Settings that may change between an interrupted run and its resumption without changing the trajectory.
RESUME_FREE_FIELDS = frozenset(
    {"checkpoint_every_steps", "log_every_steps", "max_wall_s", "eval_every_steps"}
)


@dataclass(frozen=True)
class CropTrainConfig(DictConfigMixin):
    """Settings of one crop classifier training run.

    Attributes:
        steps: optimizer steps.
        batch_size: crops per step.
        learning_rate: peak AdamW learning rate (linear warm-up, cosine decay to a tenth).
        weight_decay: AdamW weight decay.
        warmup_steps: linear warm-up steps.
        seed: initial weights and every batch.
        checkpoint_every_steps, log_every_steps, eval_every_steps: how often (0: never evaluate).
        max_wall_s: stop (resumably) after this many seconds, or None.
    """

    steps: int = 4000
    batch_size: int = 64
    learning_rate: float = 2e-3
    weight_decay: float = 1e-4
    warmup_steps: int = 200
    seed: int = 0
    checkpoint_every_steps: int = 200
    log_every_steps: int = 50
    eval_every_steps: int = 500
    max_wall_s: float | None = None

    def __post_init__(self) -> None:
        src = "CropTrainConfig"
        for name in ("steps", "batch_size", "checkpoint_every_steps", "log_every_steps"):
            check_int(src, name, getattr(self, name), 1)
        for name in ("warmup_steps", "seed", "eval_every_steps"):
            check_int(src, name, getattr(self, name), 0)
        check_positive(src, "learning_rate", self.learning_rate)
        check_range(src, "weight_decay", self.weight_decay, 0.0, 1.0)
        check_optional(check_positive, src, "max_wall_s", self.max_wall_s)


def crop_batch(
    rng: np.random.Generator, crops: np.ndarray, labels: np.ndarray, batch_size: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """Images (B, 3, S, S) float in [0, 1] and labels (B,) int64 drawn from ``crops`` (N, S, S, 3) uint8."""
    index = rng.integers(len(crops), size=batch_size)
    images = [dihedral(jitter_photometric(crops[i], rng), int(rng.integers(8))) for i in index]
    x = torch.from_numpy(np.stack(images)).permute(0, 3, 1, 2).float().div_(255.0)
    return x.contiguous(), torch.from_numpy(labels[index].astype(np.int64))


def class_weights(labels: np.ndarray, num_classes: int) -> torch.Tensor:
    """Per-class loss weights: the inverse square root of each class's share, mean 1 (absent classes 0)."""
    counts = np.bincount(labels, minlength=num_classes).astype(float)
    weights = np.where(counts > 0, 1.0 / np.sqrt(np.maximum(counts, 1.0) / max(counts.sum(), 1.0)), 0.0)
    return torch.tensor(weights / max(weights[counts > 0].mean(), 1e-12), dtype=torch.float32)


def evaluate_crops(classifier: CropClassifier, crops: np.ndarray, labels: np.ndarray) -> dict[str, float]:
    """Accuracy and balanced accuracy (the mean of the per-class recalls) on held-out crops."""
    predicted = np.concatenate(
        [classifier.classify_windows(crops[s : s + 256]).argmax(axis=1) for s in range(0, len(crops), 256)]
        or [np.zeros(0, dtype=int)]
    )
    recalls = [float(np.mean(predicted[labels == c] == c)) for c in np.unique(labels)]
    return {
        "accuracy": round(float(np.mean(predicted == labels)), 5) if len(labels) else 0.0,
        "balanced_accuracy": round(float(np.mean(recalls)), 5) if recalls else 0.0,
    }


def _lr_at(config: CropTrainConfig, step: int) -> float:
    if step < config.warmup_steps:
        return config.learning_rate * (step + 1) / config.warmup_steps
    t = (step - config.warmup_steps) / max(1, config.steps - config.warmup_steps)
    return config.learning_rate * (0.1 + 0.45 * (1 + math.cos(math.pi * min(t, 1.0))))


def _check_resumable(state: dict, run: CropTrainConfig, model_config: CropClassifierConfig) -> None:
    saved, now = state["run"], run.to_dict()
    for key in sorted(set(saved) | set(now)):
        if key not in RESUME_FREE_FIELDS and saved.get(key) != now.get(key):
            raise ConfigError(
                f"cannot resume: run setting '{key}' was {saved.get(key)!r}, now {now.get(key)!r} "
                "(use another out_dir or the same settings)"
            )
    if state["model"] != model_config.to_dict():
        raise ConfigError("cannot resume: the model configuration differs from the checkpoint's")


def train_crop_classifier(
    out_dir: str | os.PathLike,
    train: tuple[np.ndarray, np.ndarray],
    config: CropTrainConfig | None = None,
    model_config: CropClassifierConfig | None = None,
    held_out: tuple[np.ndarray, np.ndarray] | None = None,
    extra: dict[str, Any] | None = None,
) -> Path:
    """Train (or resume training) the crop classifier on ``train`` (crops, labels); returns ``final``.

    Args:
        train: crops (N, S, S, 3) uint8 and labels (N,) indexing ``model_config.class_names``.
        held_out: crops and labels scored every ``config.eval_every_steps``, or None.
        extra: metadata stored in the final checkpoint (where the crops came from).

    Raises:
        ConfigError: resuming with different settings; crops of another size than the model's input.
        CheckpointError: an unreadable ``out_dir/last``.
    """
    config = config or CropTrainConfig()
    model_config = model_config or CropClassifierConfig()
    crops, labels = train
    size = model_config.image_size_px
    if crops.shape[1:] != (size, size, 3) or len(crops) != len(labels) or not len(crops):
        raise ConfigError(
            f"train_crop_classifier: crops are {crops.shape}, expected (N > 0, {size}, {size}, 3)"
        )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    last = out / "last"
    recover_dir(last)
    model = CropNet.from_config(model_config, seed=config.seed)
    optimizer = torch.optim.AdamW(
        model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay
    )
    weights = class_weights(labels, len(model_config.class_names))
    step, last_eval = 0, None
    if last.is_dir():
        state = load_training_state(
            last, optimizer, STATE_TYPE, STATE_VERSION, lambda s: _check_resumable(s, config, model_config)
        )
        model.load_state_dict(CropNet.from_pretrained(last / "model").state_dict())
        step, last_eval = state["global_step"], state["last_eval"]
        logger.info("resuming %s at step %d", out, step)
    prepare_csv(out / "metrics.csv", METRICS_FIELDS, step)
    prepare_csv(out / "eval.csv", EVAL_FIELDS, step)

    def evaluate() -> dict[str, Any] | None:
        if held_out is None:
            return None
        model.eval()
        row = {"step": step, **evaluate_crops(CropClassifier(model), *held_out)}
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
        images, targets = crop_batch(batch_rng(config.seed, step), crops, labels, config.batch_size)
        for group in optimizer.param_groups:
            group["lr"] = _lr_at(config, step)
        loss = nnf.cross_entropy(model(images), targets, weight=weights)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
        optimizer.step()
        step += 1
        value = float(loss.detach())
        if not math.isfinite(value):
            raise FloatingPointError(f"the crop classifier loss became {value} at step {step}")
        if step % config.log_every_steps == 0:
            row = {
                "step": step,
                "loss": round(value, 6),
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
