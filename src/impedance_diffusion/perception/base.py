"""The perception seam: a scene reader turns a top-view RGB image into a :class:`SceneDescription`.

Every reader (the embedded detector, Molmo, an OpenAI-compatible VLM endpoint) implements
:class:`SceneReader`. Pixel coordinates follow the package convention: ``(u, v)`` = (column, row) floats
with integer values at pixel centres, ``v`` growing downwards; the image spans ``[-0.5, W - 0.5]`` x
``[-0.5, H - 0.5]``. Metric coordinates ``(x, y)`` are metres on the floor, ``y`` up.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Protocol, runtime_checkable

import numpy as np

from impedance_diffusion.errors import InputError, short_repr
from impedance_diffusion.validation import check_finite

PAPER_PROMPT = (
    "Analyze the drone arena image and identify all the obstacles present on the white background "
    "of the image."
)
"""The structured prompt the paper gives the VLM for obstacle detection."""


def _input_error(source: str, name: str, value: object, reason: str) -> InputError:
    return InputError(f"{source}: field '{name}' = {short_repr(value)}: {reason}")


def _finite(source: str, name: str, value: object) -> float:
    return check_finite(source, name, value, error=InputError)


@dataclass(frozen=True)
class DetectedObject:
    """One obstacle a reader found.

    Attributes:
        class_text: what the reader called it (``"red chair"``, ``"person"``); retrieval maps it to a class.
        u_px: column of the obstacle's centre (or the point the reader chose), pixels.
        v_px: row of that point, pixels (grows downwards).
        x_m: floor position ``x`` in metres, or None when no camera model was applied.
        y_m: floor position ``y`` in metres (up), or None.
        confidence: in [0, 1]; readers that give no score (VLMs) report 1.0.
        box_px: optional axis-aligned box ``(u_min, v_min, u_max, v_max)`` in pixels (detectors).
        class_name: optional database class when the reader already knows it (a closed-set detector);
            None for open-vocabulary readers, whose ``class_text`` goes through retrieval.
    """

    class_text: str
    u_px: float
    v_px: float
    x_m: float | None = None
    y_m: float | None = None
    confidence: float = 1.0
    box_px: tuple[float, float, float, float] | None = None
    class_name: str | None = None

    def __post_init__(self) -> None:
        src = "DetectedObject"
        if not isinstance(self.class_text, str) or not self.class_text.strip():
            raise _input_error(src, "class_text", self.class_text, "must be a non-empty string")
        object.__setattr__(self, "u_px", _finite(src, "u_px", self.u_px))
        object.__setattr__(self, "v_px", _finite(src, "v_px", self.v_px))
        if (self.x_m is None) != (self.y_m is None):
            raise _input_error(src, "x_m/y_m", (self.x_m, self.y_m), "give both or neither")
        if self.x_m is not None:
            object.__setattr__(self, "x_m", _finite(src, "x_m", self.x_m))
            object.__setattr__(self, "y_m", _finite(src, "y_m", self.y_m))
        conf = _finite(src, "confidence", self.confidence)
        if not 0.0 <= conf <= 1.0:
            raise _input_error(src, "confidence", self.confidence, "must be in [0, 1]")
        object.__setattr__(self, "confidence", conf)
        if self.box_px is not None:
            box = tuple(_finite(src, "box_px", b) for b in self.box_px)
            if len(box) != 4 or box[0] > box[2] or box[1] > box[3]:
                raise _input_error(src, "box_px", self.box_px, "must be (u_min, v_min, u_max, v_max)")
            object.__setattr__(self, "box_px", box)
        if self.class_name is not None and (not isinstance(self.class_name, str) or not self.class_name):
            raise _input_error(src, "class_name", self.class_name, "must be None or a non-empty string")

    @property
    def position_px(self) -> tuple[float, float]:
        """``(u, v)`` in pixels."""
        return (self.u_px, self.v_px)


@dataclass(frozen=True)
class SceneDescription:
    """What a reader saw in one image.

    Attributes:
        objects: the obstacles with image positions (may be empty when the reader only describes).
        free_text: the reader's description in words (may be empty); retrieval splits it into phrases.
        reader: name of the reader that produced it (``molmo``, ``openai``, ``embedded`` ...).
        image_size: ``(width, height)`` of the image in pixels, or None.
        raw_response: the unparsed model output, kept for logs and debugging.
        info: extra reader-specific values (timings, model id ...), JSON-serialisable.
    """

    objects: tuple[DetectedObject, ...]
    free_text: str = ""
    reader: str = ""
    image_size: tuple[int, int] | None = None
    raw_response: str = ""
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        objects = tuple(self.objects)
        for i, obj in enumerate(objects):
            if not isinstance(obj, DetectedObject):
                raise _input_error("SceneDescription", f"objects[{i}]", obj, "must be a DetectedObject")
        object.__setattr__(self, "objects", objects)
        if not isinstance(self.free_text, str):
            raise _input_error("SceneDescription", "free_text", self.free_text, "must be a string")

    @property
    def class_texts(self) -> tuple[str, ...]:
        """The ``class_text`` of every object, in order."""
        return tuple(obj.class_text for obj in self.objects)

    def with_metric_positions(self, pixel_to_metre: Callable[[np.ndarray], np.ndarray]) -> SceneDescription:
        """A copy whose objects carry floor positions.

        Args:
            pixel_to_metre: maps an (N, 2) array of ``(u, v)`` pixels to an (N, 2) array of ``(x, y)`` metres
                (e.g. a camera model's image-to-floor projection).
        """
        if not self.objects:
            return self
        uv = np.array([obj.position_px for obj in self.objects], dtype=np.float64)
        xy = np.asarray(pixel_to_metre(uv), dtype=np.float64)
        if xy.shape != uv.shape:
            raise _input_error(
                "SceneDescription", "pixel_to_metre", xy.shape, f"must return shape {uv.shape}"
            )
        objects = tuple(
            replace(obj, x_m=float(x), y_m=float(y)) for obj, (x, y) in zip(self.objects, xy, strict=True)
        )
        return replace(self, objects=objects)


@runtime_checkable
class SceneReader(Protocol):
    """Anything that reads a top-view image into a :class:`SceneDescription`."""

    name: str

    def read(self, image: np.ndarray) -> SceneDescription:
        """Read an RGB uint8 image of shape (H, W, 3)."""
        ...


def check_image(image: object, source: str = "image") -> np.ndarray:
    """Validate a reader input: an (H, W, 3) uint8 array with H, W >= 1; raises InputError otherwise."""
    if not isinstance(image, np.ndarray):
        raise _input_error(source, "image", type(image).__name__, "must be a numpy array")
    if image.ndim != 3 or image.shape[2] != 3 or image.shape[0] < 1 or image.shape[1] < 1:
        raise _input_error(source, "image.shape", image.shape, "must be (H, W, 3)")
    if image.dtype != np.uint8:
        raise _input_error(source, "image.dtype", str(image.dtype), "must be uint8")
    return image


def percent_to_pixel(x_percent: float, y_percent: float, width: int, height: int) -> tuple[float, float]:
    """Convert a point in percent of the image size (VLM pointing convention) to ``(u, v)`` pixels.

    Percent coordinates measure from the image's outer edge: 0 is the left/top edge, 100 the right/bottom
    edge. With pixel centres at integers the edges lie at -0.5 and W - 0.5, so ``u = x% / 100 * W - 0.5``.
    """
    return (x_percent / 100.0 * width - 0.5, y_percent / 100.0 * height - 0.5)
