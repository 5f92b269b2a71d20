"""Drone--obstacle impedance (force, displacement, per-pair differences), safety projection, geometry."""

import numpy as np
import pytest

from impedance_diffusion.control.obstacle_impedance import (
    ObstacleImpedance,
    ObstacleImpedanceConfig,
    PairDifferences,
    deflection_m,
    impedance_force_n,
    keep_clear,
    tangent_distance_m,
)
from impedance_diffusion.errors import ConfigError
from impedance_diffusion.world.obstacle_field import ObstacleField
from impedance_diffusion.world.scenario import Motion, Obstacle

DT = 1 / 24


def test_force_is_k_delta_plus_d_rate_plus_m_accel_and_push_only():
    # human row of Table I: m 1, k 16, d 4
    assert impedance_force_n(0.5, 0.2, 1.0, 1.0, 16.0, 4.0) == pytest.approx(16 * 0.5 + 4 * 0.2 + 1 * 1.0)
    assert impedance_force_n(0.1, -2.0, 0.0, 1.0, 16.0, 4.0) == 0.0  # leaving fast: clipped, never pulls
    assert impedance_force_n(0.1, -2.0, 0.0, 1.0, 16.0, 4.0, unilateral=False) == pytest.approx(1.6 - 8.0)


def test_displacement_is_half_force_over_mass_times_horizon_squared():
    # the paper's equation at 24 Hz gives millimetres: human, delta = 0.5 m -> 0.5 * 8 / 1 * dt^2
    assert deflection_m(8.0, 1.0, DT) == pytest.approx(0.5 * 8.0 * DT**2)
    assert deflection_m(8.0, 1.0, DT) == pytest.approx(0.00694, abs=1e-5)
    assert deflection_m(8.0, 2.0, 0.3) == pytest.approx(0.5 * 4.0 * 0.09)


def test_pair_differences_need_history_and_reset_on_exit():
    pd = PairDifferences(1, 2)
    inside = np.array([[True, False]])
    d1, dd1 = pd.update(np.array([[0.10, 0.0]]), inside, DT)
    assert d1[0, 0] == 0.0 and dd1[0, 0] == 0.0  # first step inside: no history
    d2, dd2 = pd.update(np.array([[0.15, 0.0]]), inside, DT)
    assert d2[0, 0] == pytest.approx(0.05 / DT) and dd2[0, 0] == 0.0  # one rate only: no acceleration yet
    d3, dd3 = pd.update(np.array([[0.25, 0.0]]), inside, DT)
    assert d3[0, 0] == pytest.approx(0.10 / DT)
    assert dd3[0, 0] == pytest.approx((0.10 / DT - 0.05 / DT) / DT)
    assert d3[0, 1] == 0.0 and pd.samples[0, 1] == 0  # the other pair never entered
    pd.update(np.array([[0.0, 0.0]]), np.array([[False, False]]), DT)  # leaves: history cleared
    d5, dd5 = pd.update(np.array([[0.3, 0.0]]), inside, DT)
    assert d5[0, 0] == 0.0 and dd5[0, 0] == 0.0 and pd.samples[0, 0] == 1


def test_obstacle_impedance_pushes_along_normal_with_paper_magnitude():
    imp = ObstacleImpedance(
        1, np.array([0.65]), np.array([1.0]), np.array([9.0]), np.array([5.0]), ObstacleImpedanceConfig()
    )
    normal = np.array([[[0.0, 1.0]]])
    res = imp.step(np.array([[0.45]]), normal, DT)  # delta 0.2, no history
    np.testing.assert_allclose(res.displacement_m, [[0.0, 0.5 * 9 * 0.2 * DT**2]])
    res = imp.step(np.array([[0.40]]), normal, DT)  # delta 0.25, rate 0.05 / dt
    f = 9 * 0.25 + 5 * 0.05 / DT
    np.testing.assert_allclose(res.force_n, [[f]])
    np.testing.assert_allclose(res.pair_displacement_m, [[0.5 * f * DT**2]])
    res = imp.step(np.array([[0.90]]), normal, DT)  # outside the deflection radius
    assert not res.inside.any() and not res.displacement_m.any()


def test_displacements_of_overlapping_regions_add_and_horizon_scales():
    cfg = ObstacleImpedanceConfig(horizon_s=0.3)
    imp = ObstacleImpedance(
        1, np.array([0.65, 0.65]), np.ones(2), np.array([9.0, 9.0]), np.array([5.0, 5.0]), cfg
    )
    normals = np.array([[[1.0, 0.0], [-1.0, 0.0]]])
    res = imp.step(np.array([[0.3, 0.3]]), normals, DT)
    np.testing.assert_allclose(res.displacement_m, [[0.0, 0.0]], atol=1e-12)  # opposite pushes cancel
    np.testing.assert_allclose(res.pair_displacement_m, [[0.5 * 9 * 0.35 * 0.09] * 2])


def test_tangent_distance_and_keep_clear_keep_targets_on_the_follower_side():
    field = ObstacleField((Obstacle("c", "cylinder", 0.0, 0.0, radius_m=0.1),))
    follower = np.array([[-0.5, 0.0]])
    dist, normal = field.query(follower)
    # a target straight through the pole, on its far side, is not "outside" from the follower's view
    target = np.array([[0.3, 0.0]])
    assert tangent_distance_m(target, follower, dist, normal)[0, 0] == pytest.approx(-0.4)
    out = keep_clear(target, follower, dist, normal, 0.15)
    np.testing.assert_allclose(out, [[-0.25, 0.0]])
    # a target already clear of the tangent line is left alone
    np.testing.assert_allclose(
        keep_clear(np.array([[-0.4, 0.3]]), follower, dist, normal, 0.15), [[-0.4, 0.3]]
    )


def test_keep_clear_holds_a_follower_in_a_pocket_too_narrow():
    obstacles = (
        Obstacle("a", "cylinder", -0.2, 0.0, radius_m=0.1),
        Obstacle("b", "cylinder", 0.2, 0.0, radius_m=0.1),
    )
    field = ObstacleField(obstacles)
    follower = np.array([[0.0, 0.0]])  # 0.1 m from both surfaces: no point is 0.15 m from both
    dist, normal = field.query(follower)
    out = keep_clear(np.array([[0.0, 1.0]]), follower, dist, normal, 0.15)
    np.testing.assert_allclose(out, [[0.0, 0.0]], atol=1e-9)  # holds where it is


def test_keep_clear_keeps_each_constraint_its_own_clearance():
    obstacles = (
        Obstacle("pole", "cylinder", 0.0, 0.0, radius_m=0.1),
        Obstacle("person", "human", 3.0, 0.0, radius_m=0.25),
    )
    field = ObstacleField(obstacles)
    followers = np.array([[-0.5, 0.0], [2.0, 0.0]])
    dist, normal = field.query(followers)
    targets = np.array([[0.3, 0.0], [3.0, 0.0]])  # each straight through its obstacle
    out = keep_clear(targets, followers, dist, normal, np.array([0.15, 0.38]))
    # the pole's tangent line at x = -0.1, the person's at x = 2.75: each target stops its own clearance short
    np.testing.assert_allclose(out, [[-0.25, 0.0], [2.75 - 0.38, 0.0]], atol=1e-9)


def test_keep_clear_falls_back_to_the_smaller_clearance_where_the_larger_leaves_no_room():
    obstacles = (
        Obstacle("pole", "cylinder", -0.35, 0.0, radius_m=0.1),
        Obstacle("person", "human", 0.5, 0.0, radius_m=0.25),
    )
    field = ObstacleField(obstacles)
    follower = np.array([[0.0, 0.0]])  # 0.25 m from both surfaces: room for 0.15 + 0.15, not for 0.15 + 0.38
    dist, normal = field.query(follower)
    target = np.array([[0.0, 1.0]])
    wide = np.array([0.15, 0.38])
    held = keep_clear(target, follower, dist, normal, wide)
    np.testing.assert_allclose(held, follower, atol=1e-9)  # no fallback: the follower holds
    out = keep_clear(target, follower, dist, normal, wide, fallback_clearance_m=0.15)
    np.testing.assert_allclose(out, target, atol=1e-9)  # the smaller clearance lets it move along the gap
    gaps = tangent_distance_m(out, follower, dist, normal)[0]
    assert gaps.min() >= 0.15 - 1e-9


def test_obstacle_field_matches_world_geometry_and_normals_point_away():
    obstacles = (
        Obstacle("c", "cylinder", 1.0, 1.0, radius_m=0.1),
        Obstacle("t", "trolley", 2.0, 2.0, yaw_rad=0.4, length_m=0.8, width_m=0.5),
        Obstacle("g", "gate", 1.5, 2.8, yaw_rad=0.3, opening_m=0.8, post_radius_m=0.05),
        Obstacle("h", "human", 2.5, 1.0, radius_m=0.25, motion=Motion(((3.0, 1.5), (2.6, 0.5)), 0.7, True)),
    )
    field = ObstacleField(obstacles)
    pts = np.random.default_rng(0).uniform(0.0, 3.5, (300, 2))
    for t in (0.0, 2.7, 11.0):
        centres = field.centres_at(t)
        for i, o in enumerate(obstacles):
            np.testing.assert_allclose(centres[i], o.position_at(t))
        dist, normal = field.query(pts, centres)
        eps = 1e-6
        for i, o in enumerate(obstacles):
            np.testing.assert_allclose(dist[:, i], o.signed_distance_m(pts, t), atol=1e-12)
            gx = (o.signed_distance_m(pts + [eps, 0], t) - o.signed_distance_m(pts - [eps, 0], t)) / (2 * eps)
            gy = (o.signed_distance_m(pts + [0, eps], t) - o.signed_distance_m(pts - [0, eps], t)) / (2 * eps)
            np.testing.assert_allclose(normal[:, i], np.stack([gx, gy], axis=1), atol=1e-4)
    batched, _ = field.query_batched(
        np.stack([pts[:5], pts[:5]]), np.stack([field.centres_at(0), field.centres_at(3)])
    )
    np.testing.assert_allclose(batched[1], field.query(pts[:5], field.centres_at(3))[0])


def test_obstacle_field_without_obstacles():
    field = ObstacleField(())
    dist, normal = field.query(np.zeros((3, 2)))
    assert dist.shape == (3, 0) and normal.shape == (3, 0, 2)
    np.testing.assert_array_equal(field.clearance_m(np.zeros((2, 2))), [np.inf, np.inf])


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"horizon_s": 0.0}, "horizon_s"),
        ({"escape_slide_m": -0.1}, "escape_slide_m"),
        ({"cap_at_penetration": "yes"}, "cap_at_penetration"),
    ],
)
def test_obstacle_impedance_config_validation(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        ObstacleImpedanceConfig(**kwargs)
