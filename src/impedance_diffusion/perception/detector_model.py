"""The embedded obstacle detector: a small CenterNet-style fully convolutional network.

The network maps a square RGB top view (``image_size_px`` per side) to per-class centre heatmaps and a 2-D
sub-pixel offset, both at ``output_stride`` (one output cell per ``output_stride`` x ``output_stride`` input
pixels). An encoder halves the resolution once per level; a feature-pyramid decoder climbs back to the output
level, adding each encoder level on the way, so that the heads see both fine detail (thin gate posts) and a
receptive field wider than the largest obstacle (a 1 m gate spans up to 45 pixels).

Output-cell coordinates: cell ``(i, j)`` (column, row) covers input pixels ``[i s - 0.5, (i + 1) s - 0.5]``;
an input pixel ``u`` maps to the cell coordinate ``q = (u + 0.5) / s - 0.5``. The offset head predicts
``q - i`` at cells near each centre, so a centre is ``u = (i + dq + 0.5) s - 0.5``.

A checkpoint is a folder with ``config.json`` (type, format version, model config, decoding defaults, extra
metadata) and ``model.safetensors``. Nothing is ever unpickled.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as nnf
from torch import nn

from impedance_diffusion.checkpoint_io import (
    CONFIG_NAME,
    load_configured_model,
    read_typed_config,
    write_checkpoint,
)
from impedance_diffusion.errors import CheckpointError, ConfigError, field_error
from impedance_diffusion.validation import (
    DictConfigMixin,
    check_fields,
    check_int,
    check_range,
    check_str,
    check_tuple,
    set_checked,
)

logger = logging.getLogger(__name__)

CHECKPOINT_TYPE = "impedance_diffusion.obstacle_detector"
CHECKPOINT_KIND = "detector"
FORMAT_VERSION = 1
#: The paper's five obstacle classes, in the order of the heatmap channels.
DETECTOR_CLASSES: tuple[str, ...] = ("cylinder", "chair", "trolley", "gate", "human")
_HEAT_PRIOR = 0.01  # initial heatmap probability (CenterNet's focal-loss bias prior)
# Size limits, checked before any network is built (a checkpoint's config.json is untrusted input).
MAX_DETECTOR_CHANNELS = 1024
MAX_DETECTOR_LEVELS = 6
MAX_CONVS_PER_LEVEL = 8
MAX_DETECTOR_IMAGE_PX = 2048
MAX_DETECTOR_CLASSES = 256


@dataclass(frozen=True)
class DetectorConfig(DictConfigMixin):
    """Hyperparameters of the detector network (they travel with the checkpoint).

    Attributes:
        image_size_px: side of the square input image, pixels.
        channels: encoder widths, one per level; level ``k`` runs at stride ``2 ** (k + 1)``.
        convs_per_level: 3x3 convolutions per encoder level after its strided one.
        output_stride: stride of the heads (2 or 4 ...); must be the stride of one encoder level.
        head_channels: width of the hidden 3x3 convolution of each head.
        class_names: the classes, one heatmap channel each.
    """

    image_size_px: int = 128
    channels: tuple[int, ...] = (16, 32, 48, 64)
    convs_per_level: int = 1
    output_stride: int = 4
    head_channels: int = 32
    class_names: tuple[str, ...] = DETECTOR_CLASSES

    def __post_init__(self) -> None:
        src = "DetectorConfig"
        check_int(src, "convs_per_level", self.convs_per_level, 0, MAX_CONVS_PER_LEVEL)
        check_int(src, "head_channels", self.head_channels, 1, MAX_DETECTOR_CHANNELS)
        chans = check_tuple(check_int, src, "channels", self.channels, 1, MAX_DETECTOR_CHANNELS)
        if len(chans) > MAX_DETECTOR_LEVELS:
            raise field_error(src, "channels", chans, f"must have at most {MAX_DETECTOR_LEVELS} levels")
        set_checked(self, "channels", chans)
        strides = [2 ** (k + 1) for k in range(len(chans))]
        if self.output_stride not in strides:
            raise field_error(src, "output_stride", self.output_stride, f"must be one of {strides}")
        check_int(src, "image_size_px", self.image_size_px, 8, MAX_DETECTOR_IMAGE_PX)
        if self.image_size_px % strides[-1]:
            raise field_error(
                src,
                "image_size_px",
                self.image_size_px,
                f"must be divisible by the deepest stride {strides[-1]}",
            )
        names = check_tuple(check_str, src, "class_names", self.class_names)
        if len(names) > MAX_DETECTOR_CLASSES:
            raise field_error(src, "class_names", names, f"must have at most {MAX_DETECTOR_CLASSES} classes")
        if len(set(names)) != len(names):
            raise field_error(src, "class_names", names, "must be distinct")
        set_checked(self, "class_names", names)

    @property
    def num_classes(self) -> int:
        return len(self.class_names)

    @property
    def output_size_px(self) -> int:
        """Side of the output maps, cells."""
        return self.image_size_px // self.output_stride

    @property
    def output_level(self) -> int:
        """Index of the encoder level the heads read."""
        return int(math.log2(self.output_stride)) - 1


@dataclass(frozen=True)
class DecodeConfig(DictConfigMixin):
    """How heatmaps become detections (inference settings, stored with the checkpoint as defaults).

    Attributes:
        score_threshold: minimum peak probability of a detection, in (0, 1).
        max_detections: at most this many detections per image (highest scores first).
        peak_kernel_cells: side of the max-pooling window that finds local peaks, output cells (odd).
    """

    score_threshold: float = 0.3
    max_detections: int = 32
    peak_kernel_cells: int = 3

    def __post_init__(self) -> None:
        src = "DecodeConfig"
        check_fields(self, check_range, ("score_threshold",), 0.0, 1.0, low_open=True, high_open=True)
        check_int(src, "max_detections", self.max_detections, 1, 10_000)
        check_int(src, "peak_kernel_cells", self.peak_kernel_cells, 1, 31)
        if self.peak_kernel_cells % 2 == 0:
            raise field_error(src, "peak_kernel_cells", self.peak_kernel_cells, "must be odd")


def conv_bn_relu(in_ch: int, out_ch: int, stride: int = 1) -> nn.Sequential:
    """A 3x3 convolution (no bias), batch norm and ReLU: the block both embedded networks are built of."""
    return nn.Sequential(
        nn.Conv2d(in_ch, out_ch, 3, stride=stride, padding=1, bias=False),
        nn.BatchNorm2d(out_ch),
        nn.ReLU(inplace=True),
    )


class ObstacleDetector(nn.Module):
    """Centre heatmaps and sub-cell offsets from an RGB top view.

    Args:
        config: network hyperparameters.
    """

    def __init__(self, config: DetectorConfig) -> None:
        super().__init__()
        self.config = config
        chans = config.channels
        levels = []
        for k, out_ch in enumerate(chans):
            in_ch = 3 if k == 0 else chans[k - 1]
            blocks = [conv_bn_relu(in_ch, out_ch, stride=2)] + [
                conv_bn_relu(out_ch, out_ch) for _ in range(config.convs_per_level)
            ]
            levels.append(nn.Sequential(*blocks))
        self.encoder = nn.ModuleList(levels)
        top = config.output_level
        # lateral[k] projects the coarser decoder feature (width chans[k + 1]) to chans[k] before the sum
        self.lateral = nn.ModuleList(nn.Conv2d(chans[k + 1], chans[k], 1) for k in range(top, len(chans) - 1))
        self.merge = nn.ModuleList(conv_bn_relu(chans[k], chans[k]) for k in range(top, len(chans) - 1))
        width = chans[top]
        self.heat_head = nn.Sequential(
            conv_bn_relu(width, config.head_channels), nn.Conv2d(config.head_channels, config.num_classes, 1)
        )
        self.offset_head = nn.Sequential(
            conv_bn_relu(width, config.head_channels), nn.Conv2d(config.head_channels, 2, 1)
        )
        nn.init.constant_(self.heat_head[-1].bias, -math.log((1 - _HEAT_PRIOR) / _HEAT_PRIOR))

    @classmethod
    def from_config(cls, config: DetectorConfig, seed: int = 0) -> ObstacleDetector:
        """A freshly initialised network whose weights depend only on ``seed`` (global RNG untouched)."""
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            return cls(config)

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Run the network.

        Args:
            images: (B, 3, S, S) float RGB in [0, 1], ``S = config.image_size_px``.

        Returns:
            ``(heat_logits, offsets)``: (B, C, S / s, S / s) heatmap logits (sigmoid gives the probability
            that a cell holds a centre of that class) and (B, 2, S / s, S / s) offsets ``(dq_u, dq_v)`` in
            output cells.
        """
        x = (images - 0.5) / 0.25
        feats = []
        for level in self.encoder:
            x = level(x)
            feats.append(x)
        top = self.config.output_level
        y = feats[-1]
        for k in range(len(feats) - 2, top - 1, -1):
            up = nnf.interpolate(self.lateral[k - top](y), size=feats[k].shape[-2:], mode="nearest")
            y = self.merge[k - top](feats[k] + up)
        return self.heat_head(y), self.offset_head(y)

    def num_parameters(self) -> int:
        """Number of trainable parameters."""
        return sum(p.numel() for p in self.parameters() if p.requires_grad)

    def save_pretrained(
        self, path: str | os.PathLike, decode: DecodeConfig | None = None, extra: dict[str, Any] | None = None
    ) -> Path:
        """Write ``config.json`` and ``model.safetensors`` into the folder ``path`` (created if needed).

        Args:
            path: checkpoint folder.
            decode: decoding defaults stored with the checkpoint.
            extra: further JSON-serialisable metadata (training step, evaluation numbers ...).

        Returns:
            The folder path.
        """
        meta = {
            "kind": CHECKPOINT_KIND,
            "model": self.config.to_dict(),
            "decode": (decode or DecodeConfig()).to_dict(),
            "extra": extra or {},
        }
        return write_checkpoint(path, self, CHECKPOINT_TYPE, FORMAT_VERSION, meta)

    @classmethod
    def from_pretrained(cls, path: str | os.PathLike) -> ObstacleDetector:
        """Load a checkpoint folder written by :meth:`save_pretrained` (CPU, eval mode).

        Raises:
            CheckpointError: missing folder or files, corrupt JSON or weights, wrong type or version,
                weights that do not match the configuration.
        """
        folder = Path(path)
        model = load_configured_model(folder, read_checkpoint_config(folder), DetectorConfig, cls)
        logger.info("loaded %s (%d parameters) from %s", CHECKPOINT_TYPE, model.num_parameters(), folder)
        return model


def read_checkpoint_config(path: str | os.PathLike) -> dict[str, Any]:
    """Read and check a detector checkpoint's ``config.json``.

    Returns:
        The parsed JSON (keys ``type``, ``format_version``, ``model``, ``decode``, ``extra``).

    Raises:
        CheckpointError: missing folder / file, invalid JSON, wrong type or unsupported version.
    """
    return read_typed_config(path, CHECKPOINT_TYPE, FORMAT_VERSION, (CHECKPOINT_KIND,))


def decode_defaults(path: str | os.PathLike) -> DecodeConfig:
    """The decoding settings stored with a checkpoint (library defaults when absent)."""
    folder = Path(path)
    meta = read_checkpoint_config(folder)
    try:
        return DecodeConfig.from_dict(meta.get("decode") or {}, source=str(folder / CONFIG_NAME))
    except (ConfigError, TypeError) as exc:
        raise CheckpointError(f"{folder / CONFIG_NAME}: invalid decode settings ({exc})") from exc


@dataclass(frozen=True)
class RawDetections:
    """Detections of one image in the model's input pixels.

    Attributes:
        class_ids: (N,) int64 index into ``DetectorConfig.class_names``.
        centres_px: (N, 2) float64 ``(u, v)`` in model-input pixels.
        scores: (N,) float64 peak probabilities, descending.
    """

    class_ids: Any
    centres_px: Any
    scores: Any


@torch.no_grad()
def decode_detections(
    heat_logits: torch.Tensor, offsets: torch.Tensor, output_stride: int, decode: DecodeConfig
) -> list[RawDetections]:
    """Peaks of the class-maximum heatmap become detections (one class per location).

    Args:
        heat_logits: (B, C, h, w) heatmap logits.
        offsets: (B, 2, h, w) sub-cell offsets, cells.
        output_stride: input pixels per output cell.
        decode: threshold, peak window, maximum count.

    Returns:
        One :class:`RawDetections` per image (numpy arrays).
    """
    heat = torch.sigmoid(heat_logits.float())
    score, cls = heat.max(dim=1)  # (B, h, w)
    k = decode.peak_kernel_cells
    pooled = nnf.max_pool2d(score[:, None], k, stride=1, padding=k // 2)[:, 0]
    peaks = (score >= pooled) & (score >= decode.score_threshold)
    out = []
    for b in range(heat.shape[0]):
        rows, cols = torch.nonzero(peaks[b], as_tuple=True)
        s = score[b, rows, cols]
        order = torch.argsort(s, descending=True)[: decode.max_detections]
        rows, cols, s = rows[order], cols[order], s[order]
        du, dv = offsets[b, 0, rows, cols].float(), offsets[b, 1, rows, cols].float()
        u = (cols.float() + du + 0.5) * output_stride - 0.5
        v = (rows.float() + dv + 0.5) * output_stride - 0.5
        out.append(
            RawDetections(
                class_ids=cls[b, rows, cols].numpy().astype("int64"),
                centres_px=torch.stack([u, v], dim=1).double().numpy(),
                scores=s.double().numpy(),
            )
        )
    return out
