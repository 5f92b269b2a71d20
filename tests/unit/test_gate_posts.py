"""The gate post search on a footprint map (``semantics.gate_posts``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from impedance_diffusion.semantics.gate_posts import find_gate_posts
from impedance_diffusion.world.rectify import topview_camera
from impedance_diffusion.world.scenario import Obstacle

ARENA_M = (3.5, 3.5)
SIZE_PX = 128


def _map_with_posts(gate: Obstacle, peak: float, noise: float = 0.0, seed: int = 0) -> np.ndarray:
    """(S, S) probabilities: a blob of height ``peak`` on each of ``gate``'s posts, plus uniform noise."""
    camera = topview_camera(ARENA_M, SIZE_PX)
    v, u = np.mgrid[0:SIZE_PX, 0:SIZE_PX]
    metres = camera.pixels_to_metres(np.stack([u.ravel(), v.ravel()], 1).astype(float))
    occupied = np.zeros(SIZE_PX * SIZE_PX)
    for post in gate.gate_post_centres_m():
        occupied += peak * np.exp(-(np.linalg.norm(metres - post, axis=1) ** 2) / (2 * 0.04**2))
    occupied += noise * np.random.default_rng(seed).random(occupied.shape)
    return occupied.reshape(SIZE_PX, SIZE_PX)


@pytest.mark.parametrize(
    ("yaw_rad", "opening_m", "peak"), [(0.0, 0.8, 0.9), (0.6, 0.7, 0.9), (2.4, 0.95, 0.05), (1.57, 0.6, 0.3)]
)
def test_the_posts_are_found_from_a_detection_off_the_centre_even_when_faint(yaw_rad, opening_m, peak):
    gate = Obstacle(
        "g", "gate", 1.7, 1.9, yaw_rad=yaw_rad, opening_m=opening_m, post_radius_m=0.05, height_m=1.6
    )
    occupied = _map_with_posts(gate, peak, noise=peak / 10)
    found = find_gate_posts(occupied, topview_camera(ARENA_M, SIZE_PX).metres_to_pixels, (1.8, 1.8))
    axis_err = abs((found.yaw_rad - yaw_rad + math.pi / 2) % math.pi - math.pi / 2)
    assert math.degrees(axis_err) < 4.0
    assert math.hypot(found.x_m - gate.x_m, found.y_m - gate.y_m) < 0.03
    span = opening_m + 2 * gate.post_radius_m  # centre to centre, the same whatever radius is given
    assert found.opening_m + 2 * found.post_radius_m == pytest.approx(span, abs=0.05)
    assert 0 <= found.yaw_rad < math.pi and found.score > 0


def test_an_empty_map_still_gives_a_gate_of_a_gates_size_at_the_detection():
    found = find_gate_posts(
        np.zeros((SIZE_PX, SIZE_PX)), topview_camera(ARENA_M, SIZE_PX).metres_to_pixels, (1.0, 2.0)
    )
    assert math.hypot(found.x_m - 1.0, found.y_m - 2.0) <= 0.15 * math.sqrt(2) + 1e-9
    assert 0.6 - 1e-9 <= found.opening_m <= 1.0 + 1e-9 and found.score == 0.0
