"""A drone that yields to a walker never flies onto a static obstacle: the stopping-trajectory check."""

from __future__ import annotations

import numpy as np
import pytest

from impedance_diffusion.control.drone import DroneModel
from impedance_diffusion.control.people import (
    PeopleConfig,
    choose_safe_velocity,
    predicted_separation_m,
    stopping_trajectories_m,
)
from impedance_diffusion.control.people.yielding import STATIC_CLEARANCE_M, STATIC_HORIZON_S
from impedance_diffusion.errors import ConfigError

CFG = PeopleConfig()


def _floor_gap(points_m: np.ndarray) -> np.ndarray:
    """Surface distance from a wall along y = 0 (the obstacle lies at y < 0)."""
    return np.asarray(points_m, float)[:, 1]


def test_stopping_trajectory_includes_the_momentum_and_the_braking():
    # at 1 m/s along +x, a hover candidate: decelerate at 2 m/s^2 for 0.5 s -> 0.25 m, then nothing more
    traj = stopping_trajectories_m(np.zeros(2), np.array([1.0, 0.0]), np.zeros((1, 2)), 2.0, 0.5)
    assert traj.shape == (1, 9, 2)
    assert traj[0, -1, 0] == pytest.approx(0.25)
    assert np.all(np.diff(traj[0, :, 0]) >= -1e-12)  # never moves back
    # from rest, a candidate of 1 m/s along -y: 0.25 m to reach it, 0.5 m held, 0.25 m to stop
    traj = stopping_trajectories_m(np.zeros(2), np.zeros(2), np.array([[0.0, -1.0]]), 2.0, 0.5)
    assert traj[0, -1, 1] == pytest.approx(-1.0)
    np.testing.assert_allclose(traj[0, :, 0], 0.0)


def test_a_yield_keeps_the_drones_stopping_trajectory_clear_of_a_chair():
    # the drone flies at 0.77 m/s 0.25 m from a chair's face (y = 0), a walker comes down its lane ahead:
    # the yield nearest to the desired velocity that the tangent-line check at the drone's position accepts
    # keeps on towards the chair, and with the drone's momentum and braking distance it comes within the
    # 0.15 m clearance; the stopping-trajectory check takes a yield that keeps it
    drone, vel, desired = np.array([0.0, 0.25]), np.array([0.75, -0.15]), np.array([0.94, -0.35])
    walker, walker_v, radius = np.array([[0.9, 0.9]]), np.array([[0.0, -1.4]]), np.array([0.25])
    common = dict(back_dir=np.array([-1.0, 0.0]), max_speed_m_s=1.0)
    tangent, _ = choose_safe_velocity(
        drone,
        desired,
        walker,
        walker_v,
        radius,
        CFG,
        static_dist_m=np.array([0.25]),
        static_normal=np.array([[0.0, 1.0]]),
        **common,
    )
    v, yielded = choose_safe_velocity(
        drone, desired, walker, walker_v, radius, CFG, static_gap_m=_floor_gap, drone_vel_m_s=vel, **common
    )
    assert yielded

    def lowest(u: np.ndarray) -> float:
        traj = stopping_trajectories_m(drone, vel, u[None], DroneModel().braking_m_s2, STATIC_HORIZON_S)
        return float(_floor_gap(traj[0]).min())

    assert lowest(tangent) < STATIC_CLEARANCE_M
    assert lowest(v) >= STATIC_CLEARANCE_M - 1e-9
    sep = predicted_separation_m(drone[None], v[None], walker, walker_v, radius, CFG.horizon_s)
    assert sep.min() >= CFG.min_separation_m - 1e-9  # and it still keeps clear of the walker


def test_yield_accel_is_validated():
    with pytest.raises(ConfigError, match="braking_m_s2"):
        DroneModel(braking_m_s2=0.0)


def _corridor_gap(points_m: np.ndarray) -> np.ndarray:
    """Surface distance from the two walls of a 0.6 m wide corridor along x (walls at y = +-0.3)."""
    return 0.3 - np.abs(np.asarray(points_m, float)[:, 1])


def test_a_drone_in_a_corridor_backs_away_at_least_as_fast_as_the_person_coming_down_it():
    # the walls rule out stepping aside, a person walks at 1.0 m/s straight at the hovering drone 0.40 m
    # away: only backing away at least as fast keeps the separation (a back-off capped at 0.6 m/s, or a move
    # away at 0.9 m/s, loses 0.15 m of it over the horizon)
    drone, still, walker_speed_m_s = np.zeros(2), np.zeros(2), 1.0
    walker, walker_v = np.array([[0.65, 0.0]]), np.array([[-walker_speed_m_s, 0.0]])
    radius = np.array([0.25])
    v, yielded = choose_safe_velocity(
        drone,
        np.array([0.5, 0.0]),
        walker,
        walker_v,
        radius,
        CFG,
        back_dir=np.array([-1.0, 0.0]),
        max_speed_m_s=1.2,
        static_gap_m=_corridor_gap,
        drone_vel_m_s=still,
    )
    assert yielded
    assert abs(v[1]) < 1e-9 and v[0] <= -walker_speed_m_s  # straight back, at least the person's speed
