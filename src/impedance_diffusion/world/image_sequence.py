"""A recorded camera video as a folder of frames: ``t_s -> image``, for tracking the people a mission perceived.

The frames are the folder's PNG/JPEG files in name order (zero-padded names such as ``frame_000123.png`` sort
in time order); frame ``i`` was taken at ``i / fps_hz`` seconds after the mission image (frame 0 = the mission
start). Asked for a time, the video gives the newest frame taken at or before it (the last frame after the
end). Frames are read when first asked for and must all have the size the camera expects.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from impedance_diffusion.errors import InputError, short_repr
from impedance_diffusion.image_io import read_image

__all__ = ["FRAME_SUFFIXES", "MAX_FRAMES", "ImageSequence"]

FRAME_SUFFIXES = (".png", ".jpg", ".jpeg")
"""File name endings read as frames (case-insensitive)."""
MAX_FRAMES = 100_000
"""Most frames one folder may hold."""


class ImageSequence:
    """A folder of frames taken at a fixed rate, called as ``video(t_s) -> (H, W, 3) uint8``.

    Args:
        folder: the folder of frames.
        fps_hz: frames per second of the recording.
        size_px: ``(width_px, height_px)`` every frame must have (the camera's image size).

    Raises:
        InputError: a missing folder, one without frames or with more than :data:`MAX_FRAMES`, a rate that is
            not a positive finite number of at most 1000 Hz.
    """

    def __init__(self, folder: str | os.PathLike, fps_hz: float, size_px: tuple[int, int]) -> None:
        source = os.fspath(folder)
        root = Path(source)
        if not root.is_dir():
            raise InputError(f"{source}: video folder not found (a folder of PNG/JPEG frames)")
        files = sorted(p for p in root.iterdir() if p.is_file() and p.suffix.lower() in FRAME_SUFFIXES)
        if not files:
            raise InputError(f"{source}: no frames (PNG/JPEG files) in the video folder")
        if len(files) > MAX_FRAMES:
            raise InputError(f"{source}: {len(files)} frames, more than {MAX_FRAMES}")
        if (
            isinstance(fps_hz, bool)
            or not isinstance(fps_hz, int | float)
            or not (math.isfinite(fps_hz) and 0 < fps_hz <= 1000)
        ):
            raise InputError(f"{source}: video rate fps_hz = {short_repr(fps_hz)}: must be in (0, 1000] Hz")
        self.files = tuple(files)
        self.fps_hz = float(fps_hz)
        self.size_px = (int(size_px[0]), int(size_px[1]))
        self._cached: tuple[int, np.ndarray] | None = None

    @property
    def duration_s(self) -> float:
        """Time of the last frame, seconds."""
        return (len(self.files) - 1) / self.fps_hz

    def index_at(self, t_s: float) -> int:
        """Index of the newest frame taken at or before ``t_s`` seconds (0 before the start)."""
        if not math.isfinite(t_s):
            raise InputError(f"video: t_s = {short_repr(t_s)}: must be finite")
        return min(len(self.files) - 1, max(0, math.floor(t_s * self.fps_hz + 1e-9)))

    def __call__(self, t_s: float) -> np.ndarray:
        index = self.index_at(t_s)
        if self._cached is not None and self._cached[0] == index:
            return self._cached[1]
        path = self.files[index]
        image = read_image(path)
        width, height = self.size_px
        if image.shape[:2] != (height, width):
            raise InputError(
                f"{path}: frame is {image.shape[1]}x{image.shape[0]} px, the camera's images are {width}x{height}"
            )
        self._cached = (index, image)
        return image
