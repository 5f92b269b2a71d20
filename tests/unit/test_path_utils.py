"""Polyline length, resampling, smoothing and headings on hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from impedance_diffusion.errors import InputError
from impedance_diffusion.world.polyline import (
    as_polyline,
    chaikin_smooth,
    cumulative_length,
    heading_changes_rad,
    moving_average_smooth,
    polyline_length,
    resample_by_count,
    resample_by_spacing,
    segment_headings_rad,
    segment_lengths,
    wrap_angle_rad,
)

L_PATH = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]])
SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0]])


def test_lengths():
    np.testing.assert_allclose(segment_lengths(L_PATH), [3.0, 4.0])
    np.testing.assert_allclose(cumulative_length(L_PATH), [0.0, 3.0, 7.0])
    assert polyline_length(L_PATH) == 7.0
    assert polyline_length(np.array([[1.0, 2.0]])) == 0.0
    assert polyline_length(np.array([[0.0, 0.0], [3.0, 4.0]])) == 5.0


@pytest.mark.parametrize(
    ("bad", "fragment"),
    [
        (np.zeros(3), "shape"),
        (np.zeros((2, 3)), "shape"),
        (np.zeros((0, 2)), "at least"),
        ([[0.0, math.nan]], "finite"),
    ],
)
def test_as_polyline_rejects(bad, fragment):
    with pytest.raises(InputError, match=fragment):
        as_polyline(bad)


def test_resample_by_spacing_even_and_keeps_endpoints():
    line = np.array([[0.0, 0.0], [10.0, 0.0]])
    np.testing.assert_allclose(resample_by_spacing(line, 3.0)[:, 0], [0.0, 2.5, 5.0, 7.5, 10.0])
    np.testing.assert_allclose(resample_by_spacing(line, 2.0)[:, 0], [0.0, 2.0, 4.0, 6.0, 8.0, 10.0])
    np.testing.assert_allclose(resample_by_spacing(line, 50.0), line)
    corner = resample_by_spacing(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), 0.5)
    np.testing.assert_allclose(corner, [[0, 0], [0.5, 0], [1, 0], [1, 0.5], [1, 1]], atol=1e-12)
    out = resample_by_spacing(L_PATH, 0.3)
    np.testing.assert_array_equal(out[0], L_PATH[0])
    np.testing.assert_array_equal(out[-1], L_PATH[-1])
    # ceil(7 / 0.3) = 24 intervals of arc length 7 / 24 along the L: (s, 0) up to s = 3, then (3, s - 3).
    arc = np.arange(25) * 7.0 / 24
    expected = np.where(arc[:, None] <= 3.0, np.stack([arc, 0 * arc], 1), np.stack([0 * arc + 3, arc - 3], 1))
    np.testing.assert_allclose(out, expected, atol=1e-12)


def test_resample_handles_repeats_and_degenerate_inputs():
    rep = np.array([[0.0, 0.0], [0.0, 0.0], [2.0, 0.0], [2.0, 0.0]])
    np.testing.assert_allclose(resample_by_count(rep, 3), [[0, 0], [1, 0], [2, 0]])
    np.testing.assert_array_equal(resample_by_spacing(np.array([[1.0, 2.0], [1.0, 2.0]]), 0.1), [[1.0, 2.0]])
    np.testing.assert_array_equal(resample_by_count(np.array([[1.0, 2.0]]), 3), [[1.0, 2.0]] * 3)
    for bad in (0.0, -1.0, math.inf, "x"):
        with pytest.raises(InputError, match="spacing"):
            resample_by_spacing(L_PATH, bad)
    with pytest.raises(InputError, match="count"):
        resample_by_count(L_PATH, 1)


def test_chaikin_one_iteration_by_hand_and_endpoints():
    tri = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0]])
    np.testing.assert_allclose(chaikin_smooth(tri, 1), [[0, 0], [3, 0], [4, 1], [4, 4]])
    two = chaikin_smooth(tri, 2)
    assert two.shape == (6, 2)
    np.testing.assert_array_equal(two[[0, -1]], tri[[0, -1]])
    assert polyline_length(two) < polyline_length(chaikin_smooth(tri, 1)) < polyline_length(tri)
    np.testing.assert_array_equal(chaikin_smooth(tri, 0), tri)
    with pytest.raises(InputError, match="iterations"):
        chaikin_smooth(tri, -1)


def test_moving_average_keeps_lines_and_damps_zigzag():
    line = np.stack([np.arange(7.0), 2 * np.arange(7.0)], axis=1)
    np.testing.assert_allclose(moving_average_smooth(line, 5), line)
    zig = np.stack([np.arange(9.0), np.array([0, 1] * 4 + [0], dtype=float)], axis=1)
    sm = moving_average_smooth(zig, 3)
    np.testing.assert_array_equal(sm[[0, -1]], zig[[0, -1]])
    np.testing.assert_allclose(sm[1:-1, 1], [1 / 3, 2 / 3] * 3 + [1 / 3])
    with pytest.raises(InputError, match="odd"):
        moving_average_smooth(zig, 4)


def test_wrap_and_headings():
    np.testing.assert_allclose(
        wrap_angle_rad([1.5 * np.pi, -1.5 * np.pi, 0.25]), [-np.pi / 2, np.pi / 2, 0.25]
    )
    np.testing.assert_allclose(segment_headings_rad(L_PATH), [0.0, np.pi / 2])
    np.testing.assert_allclose(heading_changes_rad(SQUARE), [np.pi / 2] * 3)
    clockwise = SQUARE[::-1]
    np.testing.assert_allclose(heading_changes_rad(clockwise), [-np.pi / 2] * 3)
    # A repeated point is not a segment, so it is not a turn.
    with_repeat = np.insert(SQUARE, 2, SQUARE[1], axis=0)
    np.testing.assert_allclose(heading_changes_rad(with_repeat), [np.pi / 2] * 3)
    # Crossing the +-pi seam: heading 170 deg then -170 deg is a 20 deg left turn.
    a, b = np.deg2rad(170.0), np.deg2rad(-170.0)
    seam = np.array([[0.0, 0.0], [np.cos(a), np.sin(a)], [np.cos(a) + np.cos(b), np.sin(a) + np.sin(b)]])
    np.testing.assert_allclose(heading_changes_rad(seam), [np.deg2rad(20.0)])
