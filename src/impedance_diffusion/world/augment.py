"""Image augmentation for renders: photometric changes and slight perspective (as a jittered camera).

Perspective is applied by rendering through a slightly perturbed homography camera rather than by warping the
image afterwards, so occupancy, targets and paths made with the same camera stay aligned with the pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter

from impedance_diffusion.errors import ConfigError, short_repr
from impedance_diffusion.world.camera import Camera, HomographyCamera


@dataclass(frozen=True)
class AugmentConfig:
    """Ranges of the random augmentations (each drawn independently per image).

    Attributes:
        brightness: max relative change of brightness (0.15 = +-15 %).
        contrast: max relative change of contrast.
        colour_shift: max per-channel additive shift, in 0-255 units.
        blur_sigma_px_max: max Gaussian blur sigma in pixels (drawn uniformly from [0, max]).
        noise_std_max: max standard deviation of additive Gaussian noise, 0-255 units.
        shadow_prob: probability of drawing soft shadows under obstacles.
        shadow_offset_m: max shadow offset in metres.
        shadow_strength: darkening factor of a shadow (0-1).
        floor_texture_prob: probability of a tiled floor texture.
        perspective_px: max corner displacement of the perspective jitter, in pixels.
        gradient: max brightness gradient across the image (uneven lighting), relative.
    """

    brightness: float = 0.15
    contrast: float = 0.15
    colour_shift: float = 8.0
    blur_sigma_px_max: float = 0.6
    noise_std_max: float = 4.0
    shadow_prob: float = 0.4
    shadow_offset_m: float = 0.06
    shadow_strength: float = 0.25
    floor_texture_prob: float = 0.3
    perspective_px: float = 1.0
    gradient: float = 0.10

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not np.isfinite(value) or value < 0:
                raise ConfigError(
                    f"AugmentConfig: field '{name}' = {short_repr(value)}: must be finite and >= 0"
                )
        for name in ("shadow_prob", "floor_texture_prob", "shadow_strength"):
            if getattr(self, name) > 1:
                raise ConfigError(
                    f"AugmentConfig: field '{name}' = {short_repr(getattr(self, name))}: must be <= 1"
                )


def apply_photometric(image: np.ndarray, config: AugmentConfig, rng: np.random.Generator) -> np.ndarray:
    """Lighting, colour shift, gradient, blur and noise on a float (H, W, 3) image in 0-255 units."""
    h, w, _ = image.shape
    mean = image.mean()
    contrast = 1 + rng.uniform(-config.contrast, config.contrast)
    brightness = 1 + rng.uniform(-config.brightness, config.brightness)
    out = ((image - mean) * contrast + mean) * brightness
    out = out + rng.uniform(-config.colour_shift, config.colour_shift, size=3)
    if config.gradient > 0:
        angle = rng.uniform(0, 2 * np.pi)
        v, u = np.mgrid[0:h, 0:w]
        ramp = np.cos(angle) * (u / max(w - 1, 1) - 0.5) + np.sin(angle) * (v / max(h - 1, 1) - 0.5)
        out = out * (1 + config.gradient * rng.uniform(0, 1) * ramp)[:, :, None]
    sigma = rng.uniform(0, config.blur_sigma_px_max)
    if sigma > 0.05:
        out = gaussian_filter(out, sigma=(sigma, sigma, 0))
    noise_std = rng.uniform(0, config.noise_std_max)
    if noise_std > 0:
        out = out + rng.normal(0, noise_std, size=out.shape)
    return out


def jitter_camera(camera: Camera, config: AugmentConfig, rng: np.random.Generator) -> Camera:
    """A homography camera whose image corners are moved by up to ``config.perspective_px`` pixels."""
    if config.perspective_px <= 0:
        return camera
    w, h = camera.width_px, camera.height_px
    corners_px = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]])
    corners_m = camera.pixels_to_metres(corners_px)
    moved_px = corners_px + rng.uniform(-config.perspective_px, config.perspective_px, size=(4, 2))
    return HomographyCamera.from_correspondences(moved_px, corners_m, w, h)
