"""Settings of one training run (kept apart from the model's hyperparameters)."""

from __future__ import annotations

from dataclasses import dataclass

from impedance_diffusion.validation import (
    DictConfigMixin,
    check_bool,
    check_choice,
    check_fields,
    check_int,
    check_non_negative,
    check_optional,
    check_range,
    check_str,
    check_tuple,
    set_checked,
)

LR_SCHEDULES = ("cosine", "constant")
MIXED_PRECISION = ("no", "fp16", "bf16")

# Fields that may change between an interrupted run and its resumption without changing the result.
MAX_EPOCHS = 100_000
MAX_BATCH_SIZE = 65_536
MAX_WORKERS = 64
RESUME_FREE_FIELDS = frozenset({"num_workers", "progress", "log_every_steps", "checkpoint_every_steps"})


@dataclass(frozen=True)
class TrainRunConfig(DictConfigMixin):
    """One training run of the top-view denoiser.

    Attributes:
        epochs: passes over the training set.
        batch_size: samples per optimizer step and process (the global batch is this x processes).
        learning_rate: peak AdamW learning rate.
        weight_decay: AdamW decoupled weight decay.
        adam_betas: AdamW (beta1, beta2).
        lr_schedule: ``"cosine"`` (to 0 at the last step) or ``"constant"``, both after linear warmup.
        warmup_steps: linear warmup length in optimizer steps.
        grad_clip_norm: global gradient-norm clip; 0 disables.
        max_steps: stop after this many optimizer steps (also the schedule's length) when set.
        seed: seeds the shuffling (per epoch), the noise and timesteps (per step) and the augmentation.
        augment_dihedral: apply a random one of the 8 flips/rotations to image and target together
            (top views have no preferred orientation).
        checkpoint_every_steps: write ``out_dir/last`` every this many steps (and at each epoch end).
        log_every_steps: append a row to ``metrics.csv`` every this many steps.
        num_workers: DataLoader worker processes.
        val_batch_size: batch size of the validation pass.
        mixed_precision: Accelerate mixed precision (``"no"`` on CPU).
        progress: show a tqdm progress bar on the main process.
        w_start: start-channel weight w_s.
        w_goal: goal-channel weight w_g.
        w_traj: trajectory-channel weight w_t.
        lambda_path: weight of the trajectory reconstruction loss.
        lambda_end: weight of the endpoint loss.
        ema_decay: keep an exponential moving average of the weights with this decay (warmed up, see
            :mod:`~impedance_diffusion.training.ema`); the final checkpoint and the validation pass use the
            average. None: no average (the raw weights are saved).
        init_from: a fresh run starts from this checkpoint folder's weights (fine-tuning; its model
            configuration must be the run's) instead of a random initialisation. None: random.
    """

    epochs: int = 30
    batch_size: int = 32
    learning_rate: float = 5e-4
    weight_decay: float = 1e-2
    adam_betas: tuple[float, float] = (0.9, 0.999)
    lr_schedule: str = "cosine"
    warmup_steps: int = 200
    grad_clip_norm: float = 1.0
    max_steps: int | None = None
    seed: int = 0
    augment_dihedral: bool = True
    checkpoint_every_steps: int = 500
    log_every_steps: int = 10
    num_workers: int = 0
    val_batch_size: int = 64
    mixed_precision: str = "no"
    progress: bool = True
    w_start: float = 1.0
    w_goal: float = 2.0
    w_traj: float = 2.0
    lambda_path: float = 1.0
    lambda_end: float = 2.0
    ema_decay: float | None = None
    init_from: str | None = None

    def __post_init__(self) -> None:
        src = "TrainRunConfig"
        check_int(src, "epochs", self.epochs, 1, MAX_EPOCHS)
        check_fields(self, check_int, ("batch_size", "val_batch_size"), 1, MAX_BATCH_SIZE)
        check_fields(self, check_int, ("checkpoint_every_steps", "log_every_steps"), 1)
        check_fields(self, check_int, ("warmup_steps", "seed"), 0)
        check_int(src, "num_workers", self.num_workers, 0, MAX_WORKERS)
        check_optional(check_int, src, "max_steps", self.max_steps, 1)
        check_fields(self, check_range, ("learning_rate",), 0.0, 1.0, low_open=True)
        weights = (
            "weight_decay",
            "grad_clip_norm",
            "w_start",
            "w_goal",
            "w_traj",
            "lambda_path",
            "lambda_end",
        )
        check_fields(self, check_non_negative, weights)
        betas = check_tuple(
            check_range, src, "adam_betas", self.adam_betas, 0.0, 1.0, length=2, high_open=True
        )
        set_checked(self, "adam_betas", betas)
        check_choice(src, "lr_schedule", self.lr_schedule, LR_SCHEDULES)
        check_choice(src, "mixed_precision", self.mixed_precision, MIXED_PRECISION)
        check_fields(self, check_bool, ("augment_dihedral", "progress"))
        check_optional(check_range, src, "ema_decay", self.ema_decay, 0.0, 1.0, low_open=True, high_open=True)
        check_optional(check_str, src, "init_from", self.init_from)
