"""Configuration of the top-view diffusion planner: model hyperparameters, sampler and path extraction.

The three are kept apart: :class:`DiffusionModelConfig` describes a trained network (it travels with the
checkpoint), :class:`SamplerConfig` how to denoise with it, :class:`ExtractionConfig` how to turn the
resulting probability map into a path. All are frozen and validated on construction.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from impedance_diffusion.errors import field_error
from impedance_diffusion.validation import (
    DictConfigMixin,
    check_bool,
    check_choice,
    check_fields,
    check_int,
    check_non_negative,
    check_optional,
    check_positive,
    check_range,
    check_tuple,
    set_checked,
)

SCHEDULERS = ("ddpm", "ddim", "dpm_solver")
# Size limits, checked before any network is built (a checkpoint's config.json is untrusted input).
MAX_CHANNELS = 1024  # widest UNet block
MAX_LEVELS = 6  # resolution levels (entries of block_out_channels)
MAX_LAYERS_PER_BLOCK = 4
MAX_SAMPLE_SIZE_PX = 512
MAX_TRAIN_TIMESTEPS = 10_000
MAX_PARAMETERS = 200_000_000  # rough estimate of the UNet's weights (800 MB as float32)
MAX_SAMPLER_STEPS = 1000
MAX_CANDIDATES = 256
MAX_BATCH_SIZE = 4096
BETA_SCHEDULES = ("squaredcos_cap_v2", "linear", "scaled_linear")


@dataclass(frozen=True)
class DiffusionModelConfig(DictConfigMixin):
    """Hyperparameters of the top-view trajectory-mask denoiser (a diffusers ``UNet2DModel``).

    The network sees the noisy 3-channel mask (start blob, goal blob, trajectory line; values in [-1, 1])
    concatenated with the RGB image in [-1, 1] (spatial conditioning) and, when ``endpoint_condition`` is
    set, the clean start and goal blobs as two more channels, so that the endpoints are known at every noise
    level (at the first steps the inpainted start/goal channels are almost pure noise). It predicts the clean
    mask x0 (``prediction_type="sample"``).

    Attributes:
        sample_size: image / mask side length in pixels (square).
        block_out_channels: UNet channel widths, one per resolution level.
        layers_per_block: ResNet layers per UNet block.
        attention_levels: per level, whether the block has self-attention (defaults to none).
        mid_attention: self-attention in the UNet's middle block.
        norm_num_groups: GroupNorm groups; must divide every entry of ``block_out_channels``.
        endpoint_condition: add the clean start/goal blobs as 2 extra input channels.
        num_train_timesteps: diffusion steps T of the training schedule.
        beta_schedule: diffusers beta schedule name.
        clip_sample_range: the predicted x0 is clipped to [-range, range].
        start_sigma_px: standard deviation of the start blob, pixels.
        goal_sigma_px: standard deviation of the goal blob, pixels.
        trajectory_sigma_px: standard deviation of the soft trajectory line, pixels.
    """

    sample_size: int = 64
    block_out_channels: tuple[int, ...] = (16, 32, 64, 128)
    layers_per_block: int = 1
    attention_levels: tuple[bool, ...] | None = None
    mid_attention: bool = False
    norm_num_groups: int = 8
    endpoint_condition: bool = True
    num_train_timesteps: int = 100
    beta_schedule: str = "squaredcos_cap_v2"
    clip_sample_range: float = 1.0
    start_sigma_px: float = 0.9
    goal_sigma_px: float = 0.9
    trajectory_sigma_px: float = 0.75

    def __post_init__(self) -> None:
        src = "DiffusionModelConfig"
        check_int(src, "layers_per_block", self.layers_per_block, 1, MAX_LAYERS_PER_BLOCK)
        check_int(src, "norm_num_groups", self.norm_num_groups, 1, MAX_CHANNELS)
        check_int(src, "num_train_timesteps", self.num_train_timesteps, 2, MAX_TRAIN_TIMESTEPS)
        chans = check_tuple(check_int, src, "block_out_channels", self.block_out_channels, 1, MAX_CHANNELS)
        if len(chans) > MAX_LEVELS:
            raise field_error(src, "block_out_channels", chans, f"must have at most {MAX_LEVELS} levels")
        set_checked(self, "block_out_channels", chans)
        if self.approx_num_parameters > MAX_PARAMETERS:
            raise field_error(
                src,
                "block_out_channels",
                chans,
                f"network too large (about {self.approx_num_parameters:.2e} weights > {MAX_PARAMETERS:.0e})",
            )
        if any(c % self.norm_num_groups for c in chans):
            raise field_error(src, "norm_num_groups", self.norm_num_groups, "must divide every block width")
        check_int(src, "sample_size", self.sample_size, 8, MAX_SAMPLE_SIZE_PX)
        if self.sample_size % (2 ** (len(chans) - 1)):
            raise field_error(
                src,
                "sample_size",
                self.sample_size,
                f"must be divisible by 2**{len(chans) - 1} (one halving per extra level)",
            )
        if self.attention_levels is not None:
            levels = check_tuple(
                check_bool, src, "attention_levels", self.attention_levels, length=len(chans)
            )
            set_checked(self, "attention_levels", levels)
        check_fields(self, check_bool, ("mid_attention", "endpoint_condition"))
        check_choice(src, "beta_schedule", self.beta_schedule, BETA_SCHEDULES)
        sigmas = ("start_sigma_px", "goal_sigma_px", "trajectory_sigma_px")
        check_fields(self, check_positive, ("clip_sample_range", *sigmas))

    @property
    def approx_num_parameters(self) -> int:
        """Rough number of UNet weights: the 3x3 convolutions of the ResNet blocks (about 2/3 of the real count)."""
        layers = self.layers_per_block
        convs = sum(9 * c * c * (2 * layers + 2 * (layers + 1)) for c in self.block_out_channels)
        return int(convs + 36 * self.block_out_channels[-1] ** 2)

    @property
    def mask_channels(self) -> int:
        """Channels of the denoised mask (start, goal, trajectory)."""
        return 3

    @property
    def in_channels(self) -> int:
        """Input channels of the UNet: noisy mask + RGB image (+ clean start/goal blobs)."""
        return 6 + (2 if self.endpoint_condition else 0)


@dataclass(frozen=True)
class SamplerConfig(DictConfigMixin):
    """How to denoise: scheduler, number of steps, candidates per query, seed.

    Attributes:
        scheduler: ``"ddpm"`` (the paper's reference, 100 steps), ``"ddim"`` or ``"dpm_solver"`` (few-step).
        num_steps: denoising steps; at most the model's ``num_train_timesteps``.
        num_candidates: K masks sampled per query in one batch; the best extracted path is kept.
        seed: seed of the ``torch.Generator`` that draws all noise (same seed, same output).
        eta: DDIM stochasticity (0 = deterministic DDIM); ignored by the other schedulers.
        inpaint: replace the start/goal channels by the known ones at every step.
        max_batch_size: largest network batch (queries x candidates); larger requests are chunked.
        retry_num_steps: denoising steps of the candidates sampled after the first round, for the queries
            with no valid candidate yet (see ``ValidityConfig.max_candidates``); None: ``num_steps``. Few
            steps for the first round and more for the hard queries keep the common query fast.
    """

    scheduler: str = "ddim"
    num_steps: int = 10
    num_candidates: int = 2
    seed: int = 0
    eta: float = 0.0
    inpaint: bool = True
    max_batch_size: int = 256
    retry_num_steps: int | None = None

    def __post_init__(self) -> None:
        src = "SamplerConfig"
        check_choice(src, "scheduler", self.scheduler, SCHEDULERS)
        check_int(src, "num_steps", self.num_steps, 1, MAX_SAMPLER_STEPS)
        check_optional(check_int, src, "retry_num_steps", self.retry_num_steps, 1, MAX_SAMPLER_STEPS)
        check_int(src, "num_candidates", self.num_candidates, 1, MAX_CANDIDATES)
        check_int(src, "max_batch_size", self.max_batch_size, 1, MAX_BATCH_SIZE)
        check_int(src, "seed", self.seed, 0)
        check_fields(self, check_range, ("eta",), 0.0, 1.0)
        check_bool(src, "inpaint", self.inpaint)

    def for_retries(self) -> SamplerConfig:
        """The settings of the rounds after the first (``retry_num_steps`` steps)."""
        if self.retry_num_steps is None or self.retry_num_steps == self.num_steps:
            return self
        return replace(self, num_steps=self.retry_num_steps)

    @classmethod
    def reference(cls, num_candidates: int = 1, seed: int = 0) -> SamplerConfig:
        """The paper's mode: 100 DDPM steps."""
        return cls(scheduler="ddpm", num_steps=100, num_candidates=num_candidates, seed=seed)


@dataclass(frozen=True)
class ExtractionConfig(DictConfigMixin):
    """Probability map -> path extraction and candidate scoring.

    Attributes:
        eps: floor of the probability before taking ``-log p`` (bounds the per-pixel cost at ``-log eps``).
        step_cost: constant added to every pixel's cost, so that among equally likely routes the shorter wins.
        smooth_window: odd moving-average window (in path pixels) applied to the pixel route; 1 = none.
        spacing_px: spacing of the resampled waypoints, pixels (of the 64x64 model grid).
        length_penalty: candidate score = mean log p along the route - penalty * (length / straight - 1).
            0.5: on the paper scenarios the selected plans' length / A* is 1.000 against 1.021 with 0.1 (one
            candidate of two circled a cylinder), the same validity, clearance and collision ratio.
    """

    eps: float = 1e-4
    step_cost: float = 0.05
    smooth_window: int = 5
    spacing_px: float = 2.0
    length_penalty: float = 0.5

    def __post_init__(self) -> None:
        src = "ExtractionConfig"
        check_fields(self, check_range, ("eps",), 0.0, 1.0, low_open=True, high_open=True)
        check_int(src, "smooth_window", self.smooth_window, 1)
        if self.smooth_window % 2 == 0:
            raise field_error(src, "smooth_window", self.smooth_window, "must be odd")
        check_fields(self, check_positive, ("spacing_px",))
        check_fields(self, check_non_negative, ("step_cost", "length_penalty"))
