"""The one approach-speed limiter: the component towards a surface is capped, nothing else moves."""

import numpy as np
import pytest

from impedance_diffusion.control.approach import approach_speed_m_s, limit_approach, limit_speed, scale_within

AWAY = np.array([1.0, 0.0])  # the surface lies on the -x side; its normal points to +x


def test_approach_towards_the_surface_is_capped_at_the_bound_and_the_tangent_kept():
    v = limit_approach(np.array([-1.0, 0.4]), AWAY, 0.3)
    assert approach_speed_m_s(v, AWAY) == pytest.approx(0.3)
    assert v == pytest.approx([-0.3, 0.4])


def test_receding_and_slow_approaches_are_untouched():
    for v in (np.array([0.8, -0.2]), np.array([-0.1, 0.5])):
        assert limit_approach(v, AWAY, 0.3) == pytest.approx(v)


def test_a_bound_below_zero_asks_to_recede_that_fast():
    v = limit_approach(np.array([0.1, 0.2]), AWAY, -0.5)
    assert v == pytest.approx([0.5, 0.2])


def test_batched_rows_are_capped_each_at_its_own_bound():
    normals = np.array([[0.0, 1.0], [-1.0, 0.0]])
    v = limit_approach(np.array([[0.3, -2.0], [2.0, 1.0]]), normals, np.array([0.5, 1.5]))
    assert v == pytest.approx(np.array([[0.3, -0.5], [1.5, 1.0]]))
    assert approach_speed_m_s(v, normals) == pytest.approx([0.5, 1.5])


def test_scale_within_brings_every_approach_within_its_bound():
    approach = np.array([[1.0, 0.5], [0.2, 0.1], [1.0, 0.0]])
    bound = np.array([[0.5, 0.4], [0.3, 0.3], [-0.2, 1.0]])
    assert scale_within(approach, bound) == pytest.approx([0.5, 1.0, 0.0])


def test_limit_speed_keeps_direction():
    assert limit_speed(np.array([3.0, 4.0]), 1.0) == pytest.approx([0.6, 0.8])
    rows = limit_speed(np.array([[3.0, 4.0], [0.1, 0.0]]), np.array([2.5, 1.0]))
    assert rows == pytest.approx(np.array([[1.5, 2.0], [0.1, 0.0]]))
