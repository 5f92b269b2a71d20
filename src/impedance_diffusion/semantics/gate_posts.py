"""A gate's two posts found on the learned footprint map around its detection.

A gate stands on two thin posts (``GATE_POST_RADIUS_M``, 1-3 px of the segmenter's top view) whose footprints the
segmenter often marks too faintly to pass its threshold, while the detector still finds the gate. The posts are
then searched for directly: the pair of points, ``GATE_OPENING_M`` plus a post's diameter apart and centred within
``search_m`` of the detection, on which the map's obstacle probability is highest (the weaker post counts most).
On the validation renders, around the true centres, the axis found lies within 10 degrees of the true one for 92 %
of the gates (median 1.4 degrees), even where the map's probability on the posts is a few hundredths.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from impedance_diffusion.world.class_sizes import GATE_OPENING_M, GATE_POST_RADIUS_M

#: Post axis directions searched, degrees (0 <= angle < 180).
ANGLE_STEP_DEG = 3.0
#: Grid step of the centre and of the half-span searched, metres.
POSITION_STEP_M = 0.03
#: A found post moves to the map's centre of mass within this radius, sampled at this step, metres.
REFINE_RADIUS_M = 0.06
REFINE_STEP_M = 0.01
#: Weight of the stronger post in a pair's score (the weaker post counts 1).
STRONGER_POST_WEIGHT = 0.25


@dataclass(frozen=True)
class GatePosts:
    """The best pair of posts: the gate's centre ``(x_m, y_m)``, the axis the posts lie on (``yaw_rad``, the
    scenario's gate yaw: posts along the gate's local y axis), the clear ``opening_m`` between posts of
    ``post_radius_m``, and ``score``, the weaker post's map probability plus a quarter of their mean."""

    x_m: float
    y_m: float
    yaw_rad: float
    opening_m: float
    post_radius_m: float
    score: float


def find_gate_posts(
    occupied: np.ndarray,
    metres_to_pixels,
    centre_m: tuple[float, float],
    search_m: float = 0.15,
    post_radius_m: float = GATE_POST_RADIUS_M[1],
) -> GatePosts:
    """The pair of gate posts on ``occupied`` that best explains a gate detected at ``centre_m``.

    Args:
        occupied: (S, S) the footprint map's probability that something stands on each pixel.
        metres_to_pixels: the map's camera, ``(N, 2) metres -> (N, 2) pixels (u, v)``.
        centre_m: the detection's floor point, metres.
        search_m: the gate's centre is searched within this many metres of ``centre_m`` (each axis).
        post_radius_m: radius given to the posts, metres.
    """
    offsets = np.arange(-search_m, search_m + 1e-9, POSITION_STEP_M)
    cx, cy = np.meshgrid(centre_m[0] + offsets, centre_m[1] + offsets, indexing="ij")
    centres = np.stack([cx.ravel(), cy.ravel()], axis=1)  # (C, 2)
    angles = np.deg2rad(np.arange(0.0, 180.0, ANGLE_STEP_DEG))  # (A,)
    axes = np.stack([-np.sin(angles), np.cos(angles)], axis=1)  # (A, 2): a gate's local y axis
    low, high = GATE_OPENING_M[0] / 2 + post_radius_m, GATE_OPENING_M[1] / 2 + post_radius_m
    halves = np.arange(low, high + 1e-9, POSITION_STEP_M)  # (H,)
    step = axes[None, :, None, :] * halves[None, None, :, None]  # (1, A, H, 2)
    posts = np.stack([centres[:, None, None, :] + step, centres[:, None, None, :] - step])  # (2, C, A, H, 2)
    values = _sampled(occupied, metres_to_pixels, posts.reshape(-1, 2)).reshape(posts.shape[:-1])
    score = values.min(axis=0) + STRONGER_POST_WEIGHT * values.mean(axis=0)  # (C, A, H)
    c, a, h = np.unravel_index(int(np.argmax(score)), score.shape)
    found = posts[:, c, a, h]  # (2, 2)
    refined = np.stack([_centre_of_mass_m(occupied, metres_to_pixels, p) for p in found])
    centre, along = refined.mean(axis=0), refined[0] - refined[1]
    yaw = math.atan2(-along[0], along[1]) % math.pi
    half = float(np.clip(np.linalg.norm(along) / 2, low, high))
    return GatePosts(
        float(centre[0]),
        float(centre[1]),
        yaw,
        float(2 * (half - post_radius_m)),
        post_radius_m,
        float(score[c, a, h]),
    )


def _centre_of_mass_m(occupied: np.ndarray, metres_to_pixels, post_m: np.ndarray) -> np.ndarray:
    """``post_m`` moved to the map's probability-weighted centre within ``REFINE_RADIUS_M`` of it (it stays
    where it is where the map holds nothing there)."""
    offsets = np.arange(-REFINE_RADIUS_M, REFINE_RADIUS_M + 1e-9, REFINE_STEP_M)
    dx, dy = np.meshgrid(offsets, offsets, indexing="ij")
    inside = np.hypot(dx, dy) <= REFINE_RADIUS_M
    points = post_m + np.stack([dx[inside], dy[inside]], axis=1)
    mass = _sampled(occupied, metres_to_pixels, points)
    if mass.sum() <= 1e-6:
        return post_m
    return (points * mass[:, None]).sum(axis=0) / mass.sum()


def _sampled(occupied: np.ndarray, metres_to_pixels, points_m: np.ndarray) -> np.ndarray:
    """(N,) the map's probability at floor points ``points_m`` (N, 2), bilinear, 0 off the map."""
    uv = metres_to_pixels(points_m)
    return ndimage.map_coordinates(
        np.asarray(occupied, float), [uv[:, 1], uv[:, 0]], order=1, mode="constant", cval=0.0
    )
