"""The embedded footprint segmenter: which floor cells of the arena's top view an obstacle stands on, and its class.

A small U-Net maps the square RGB top view of the arena (the view the detector reads, ``image_size_px`` per
side) to per-pixel logits over ``floor`` and the obstacle classes (:data:`FOOTPRINT_CLASSES`). The target of a
pixel is what stands on its floor point: the *base* of the object, not its leaning silhouette nor its shadow,
so a tall object seen off the camera's nadir, a dark wood grain or a glare patch are floor where nothing
stands. Learned from the photoreal renders (:mod:`impedance_diffusion.scenes.photoreal`) and the flat-look
renders, it replaces the floor colour model of :mod:`impedance_diffusion.semantics.footprints` on photographs.

Encoder level ``k`` runs at stride ``2 ** k`` (level 0 at full resolution); a decoder climbs back to level 0,
adding each encoder level on the way, and a 1x1 head gives the logits at full resolution.

A checkpoint is a folder with ``config.json`` (type, format version, model config, extra metadata) and
``model.safetensors``. Nothing is ever unpickled.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as nnf
from torch import nn

from impedance_diffusion.errors import InputError, field_error
from impedance_diffusion.perception.detector_model import conv_bn_relu
from impedance_diffusion.perception.embedded_net import EmbeddedNet
from impedance_diffusion.validation import DictConfigMixin, check_int, check_str, check_tuple, set_checked

CHECKPOINT_TYPE = "impedance_diffusion.footprint_segmenter"
CHECKPOINT_KIND = "footprints"
FORMAT_VERSION = 1
#: Channel 0 is free floor; the rest are what may stand on it (walls and clutter are ``unknown``).
FOOTPRINT_CLASSES: tuple[str, ...] = ("floor", "cylinder", "chair", "trolley", "gate", "human", "unknown")
MAX_FOOTPRINT_CHANNELS = 512
MAX_FOOTPRINT_LEVELS = 7
MAX_FOOTPRINT_IMAGE_PX = 1024


@dataclass(frozen=True)
class FootprintConfig(DictConfigMixin):
    """Hyperparameters of the footprint segmenter (they travel with the checkpoint).

    Attributes:
        image_size_px: side of the square input top view, pixels.
        channels: widths of the encoder levels; level ``k`` runs at stride ``2 ** k``.
        class_names: the output channels; the first is free floor.
    """

    image_size_px: int = 128
    channels: tuple[int, ...] = (16, 24, 32, 48, 64)
    class_names: tuple[str, ...] = FOOTPRINT_CLASSES

    def __post_init__(self) -> None:
        src = "FootprintConfig"
        chans = check_tuple(check_int, src, "channels", self.channels, 1, MAX_FOOTPRINT_CHANNELS)
        if not 2 <= len(chans) <= MAX_FOOTPRINT_LEVELS:
            raise field_error(src, "channels", chans, f"must have 2 to {MAX_FOOTPRINT_LEVELS} levels")
        set_checked(self, "channels", chans)
        check_int(src, "image_size_px", self.image_size_px, 8, MAX_FOOTPRINT_IMAGE_PX)
        deepest = 2 ** (len(chans) - 1)
        if self.image_size_px % deepest:
            raise field_error(
                src, "image_size_px", self.image_size_px, f"must be divisible by the deepest stride {deepest}"
            )
        names = check_tuple(check_str, src, "class_names", self.class_names)
        if len(names) < 2 or len(set(names)) != len(names) or names[0] != "floor":
            raise field_error(src, "class_names", names, "must be distinct, at least two, the first 'floor'")
        set_checked(self, "class_names", names)

    @property
    def num_classes(self) -> int:
        return len(self.class_names)


class FootprintNet(EmbeddedNet):
    """Per-pixel floor / class logits of an RGB top view.

    Args:
        config: network hyperparameters.
    """

    checkpoint_type = CHECKPOINT_TYPE
    checkpoint_kind = CHECKPOINT_KIND
    format_version = FORMAT_VERSION
    config_cls = FootprintConfig

    def __init__(self, config: FootprintConfig) -> None:
        super().__init__(config)
        chans = config.channels
        levels = [nn.Sequential(conv_bn_relu(3, chans[0]), conv_bn_relu(chans[0], chans[0]))]
        for k in range(1, len(chans)):
            levels.append(
                nn.Sequential(
                    conv_bn_relu(chans[k - 1], chans[k], stride=2), conv_bn_relu(chans[k], chans[k])
                )
            )
        self.encoder = nn.ModuleList(levels)
        # lateral[k] projects the coarser decoder feature (width chans[k + 1]) to chans[k] before the sum
        self.lateral = nn.ModuleList(nn.Conv2d(chans[k + 1], chans[k], 1) for k in range(len(chans) - 1))
        self.merge = nn.ModuleList(conv_bn_relu(chans[k], chans[k]) for k in range(len(chans) - 1))
        self.head = nn.Conv2d(chans[0], config.num_classes, 1)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """Run the network.

        Args:
            images: (B, 3, S, S) float RGB in [0, 1], ``S = config.image_size_px``.

        Returns:
            (B, C, S, S) logits over ``config.class_names`` (softmax over C gives each pixel's probabilities).
        """
        x = (images - 0.5) / 0.25
        feats = []
        for level in self.encoder:
            x = level(x)
            feats.append(x)
        y = feats[-1]
        for k in range(len(feats) - 2, -1, -1):
            up = nnf.interpolate(
                self.lateral[k](y), size=feats[k].shape[-2:], mode="bilinear", align_corners=False
            )
            y = self.merge[k](feats[k] + up)
        return self.head(y)


@dataclass(frozen=True)
class FootprintMap:
    """What the segmenter sees on one top view.

    Attributes:
        probabilities: (C, S, S) float32 per-pixel class probabilities (channel 0 free floor).
        class_names: the channels.
    """

    probabilities: np.ndarray
    class_names: tuple[str, ...]

    @property
    def occupied(self) -> np.ndarray:
        """(S, S) float32: the probability that something stands on each pixel (1 - floor)."""
        return 1.0 - self.probabilities[0]


class FootprintSegmenter:
    """The footprint segmenter at inference: top views in, :class:`FootprintMap` out.

    Args:
        model: the network (put into eval mode).
        info: metadata (checkpoint path ...).
    """

    def __init__(self, model: FootprintNet, info: dict[str, Any] | None = None) -> None:
        self.model = model.eval()
        self.info = dict(info or {})

    @classmethod
    def from_pretrained(cls, path: str | os.PathLike | None = None) -> FootprintSegmenter:
        """Load the shipped (``path`` None) or any footprint checkpoint folder.

        Raises:
            CheckpointError: missing or corrupt checkpoint.
        """
        if path is None:
            from impedance_diffusion.assets import FOOTPRINT_CHECKPOINT

            path = FOOTPRINT_CHECKPOINT
        return cls(FootprintNet.from_pretrained(path), {"checkpoint": str(path)})

    @property
    def image_size_px(self) -> int:
        return self.model.config.image_size_px

    def segment(self, views: list[np.ndarray]) -> list[FootprintMap]:
        """Footprint maps of square (S, S, 3) uint8 top views, ``S = image_size_px``.

        Raises:
            InputError: a view that is not (S, S, 3) uint8.
        """
        size = self.image_size_px
        for view in views:
            if not (
                isinstance(view, np.ndarray) and view.dtype == np.uint8 and view.shape == (size, size, 3)
            ):
                shape = getattr(view, "shape", None)
                raise InputError(
                    f"FootprintSegmenter.segment: a view is {shape}, expected ({size}, {size}, 3) uint8"
                )
        if not views:
            return []
        x = torch.from_numpy(np.stack(views)).permute(0, 3, 1, 2).float().div_(255.0)
        with torch.inference_mode():
            probs = torch.softmax(self.model(x), dim=1).numpy().astype(np.float32)
        return [FootprintMap(p, self.model.config.class_names) for p in probs]
