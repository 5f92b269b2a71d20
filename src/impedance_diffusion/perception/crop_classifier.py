"""The embedded crop classifier: the class of one perceived obstacle from a floor window around it.

The detector reads the whole arena at 128 px with one set of heatmaps for every object at once, and on
photoreal frames names about 0.7 of the objects perception keeps right. Perception therefore looks again at
each footprint it found: a floor window
(:func:`~impedance_diffusion.perception.crop_data.floor_window`, ``window_m`` per side at ``image_size_px``)
centred on it, classified by a small convolutional network into :data:`CROP_CLASSES`
(:func:`impedance_diffusion.semantics.world.perceive_world` decides when that class replaces the detector's).

A checkpoint is a folder with ``config.json`` (type, format version, model config, extra metadata) and
``model.safetensors``. Nothing is ever unpickled.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from impedance_diffusion.errors import InputError, field_error
from impedance_diffusion.perception.crop_data import CROP_CLASSES, floor_window
from impedance_diffusion.perception.detector_model import conv_bn_relu
from impedance_diffusion.perception.embedded_net import EmbeddedNet
from impedance_diffusion.validation import (
    DictConfigMixin,
    check_int,
    check_positive,
    check_str,
    check_tuple,
    set_checked,
)

CHECKPOINT_TYPE = "impedance_diffusion.crop_classifier"
CHECKPOINT_KIND = "crop_classifier"
FORMAT_VERSION = 1
MAX_CROP_CHANNELS = 512
MAX_CROP_IMAGE_PX = 512


@dataclass(frozen=True)
class CropClassifierConfig(DictConfigMixin):
    """Hyperparameters of the crop classifier (they travel with the checkpoint).

    Attributes:
        image_size_px: side of the square input window, pixels.
        window_m: side of the floor window the input shows, metres.
        channels: widths of the stages; stage ``k > 0`` halves the resolution.
        class_names: the output classes.
    """

    image_size_px: int = 64
    window_m: float = 1.5
    channels: tuple[int, ...] = (24, 32, 48, 64, 96)
    class_names: tuple[str, ...] = CROP_CLASSES

    def __post_init__(self) -> None:
        src = "CropClassifierConfig"
        chans = check_tuple(check_int, src, "channels", self.channels, 1, MAX_CROP_CHANNELS)
        if not 1 <= len(chans) <= 8:
            raise field_error(src, "channels", chans, "must have 1 to 8 stages")
        set_checked(self, "channels", chans)
        check_int(src, "image_size_px", self.image_size_px, 8, MAX_CROP_IMAGE_PX)
        check_positive(src, "window_m", self.window_m)
        names = check_tuple(check_str, src, "class_names", self.class_names)
        if len(names) < 2 or len(set(names)) != len(names):
            raise field_error(src, "class_names", names, "must be at least two distinct names")
        set_checked(self, "class_names", names)


class CropNet(EmbeddedNet):
    """Class logits of RGB floor windows.

    Args:
        config: network hyperparameters.
    """

    checkpoint_type = CHECKPOINT_TYPE
    checkpoint_kind = CHECKPOINT_KIND
    format_version = FORMAT_VERSION
    config_cls = CropClassifierConfig

    def __init__(self, config: CropClassifierConfig) -> None:
        super().__init__(config)
        chans = config.channels
        stages = [conv_bn_relu(3, chans[0])]
        for k in range(1, len(chans)):
            stages.append(
                nn.Sequential(
                    conv_bn_relu(chans[k - 1], chans[k], stride=2), conv_bn_relu(chans[k], chans[k])
                )
            )
        self.features = nn.Sequential(*stages)
        self.head = nn.Linear(chans[-1], len(config.class_names))

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """Run the network.

        Args:
            images: (B, 3, S, S) float RGB in [0, 1], ``S = config.image_size_px``.

        Returns:
            (B, C) logits over ``config.class_names``.
        """
        x = self.features((images - 0.5) / 0.25)
        return self.head(x.mean(dim=(2, 3)))


class CropClassifier:
    """The crop classifier at inference: an image and floor points in, class probabilities out.

    Args:
        model: the network (put into eval mode).
        info: metadata (checkpoint path ...).
    """

    def __init__(self, model: CropNet, info: dict[str, Any] | None = None) -> None:
        self.model = model.eval()
        self.info = dict(info or {})

    @classmethod
    def from_pretrained(cls, path: str | os.PathLike | None = None) -> CropClassifier:
        """Load the shipped (``path`` None) or any crop classifier checkpoint folder.

        Raises:
            CheckpointError: missing or corrupt checkpoint.
        """
        if path is None:
            from impedance_diffusion.assets import CROP_CLASSIFIER_CHECKPOINT

            path = CROP_CLASSIFIER_CHECKPOINT
        return cls(CropNet.from_pretrained(path), {"checkpoint": str(path)})

    @property
    def class_names(self) -> tuple[str, ...]:
        return self.model.config.class_names

    def classify_windows(self, windows: np.ndarray) -> np.ndarray:
        """(N, C) float32 class probabilities of floor windows (N, S, S, 3) uint8, ``S = image_size_px``.

        Raises:
            InputError: windows of another shape or type.
        """
        size = self.model.config.image_size_px
        if not (
            isinstance(windows, np.ndarray)
            and windows.dtype == np.uint8
            and windows.shape[1:] == (size, size, 3)
        ):
            raise InputError(
                f"CropClassifier: windows are {getattr(windows, 'shape', None)}, expected (N, {size}, {size}, 3) uint8"
            )
        if not len(windows):
            return np.zeros((0, len(self.class_names)), dtype=np.float32)
        x = torch.from_numpy(windows).permute(0, 3, 1, 2).float().div_(255.0)
        with torch.inference_mode():
            return torch.softmax(self.model(x), dim=1).numpy().astype(np.float32)

    def classify(self, image: np.ndarray, camera, centres_m: np.ndarray) -> np.ndarray:
        """(N, C) class probabilities of what stands at floor points ``centres_m`` (N, 2, metres) of ``image``
        ((H, W, 3) uint8 RGB of ``camera``)."""
        config = self.model.config
        windows = [
            floor_window(image, camera, (float(x), float(y)), config.window_m, config.image_size_px)
            for x, y in np.asarray(centres_m, float).reshape(-1, 2)
        ]
        size = config.image_size_px
        return self.classify_windows(
            np.stack(windows) if windows else np.zeros((0, size, size, 3), dtype=np.uint8)
        )
