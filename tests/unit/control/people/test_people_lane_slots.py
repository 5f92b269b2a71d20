"""Goal slots clear of people's lanes (control.people.lane_slots) and the approach-speed limit (control.people)."""

from __future__ import annotations

import numpy as np
import pytest

from impedance_diffusion.control.clearances import Clearances
from impedance_diffusion.control.people import PeopleConfig, limit_approach_speed
from impedance_diffusion.control.people.lane_slots import (
    LaneSlotConfig,
    LaneSlots,
    arcs_keep_apart,
    candidate_angles,
    candidate_slots_m,
    slot_margin_m,
    wrap_rad,
)
from impedance_diffusion.control.people.tracks import LANE_MEMORY_S, ObstacleTracks
from impedance_diffusion.control.people.yielding import (
    STATIC_CLEARANCE_M,
    STATIC_CLEARANCE_MIN_M,
    STATIC_HORIZON_S,
)
from impedance_diffusion.errors import ConfigError

BASE = np.deg2rad([120.0, 240.0])  # the default angles of two followers: trailing the leader
GOAL = np.array([2.8, 1.75])
R_M = 0.55
CFG = LaneSlotConfig()
LANE_CLEARANCE_M = Clearances().lane_m


def _lane_at_x(x_m: float, t_s: float = 0.0) -> ObstacleTracks:
    """A walker tracked at (x_m, 1.0) walking in +y (a lane along x = x_m)."""
    lanes = ObstacleTracks(1)
    lanes.update(np.array([[x_m, 1.0]]), t_s, np.array([[0.0, 0.7]]))
    return lanes


def _margins(slots: LaneSlots, lanes: ObstacleTracks) -> np.ndarray:
    xy = candidate_slots_m(GOAL, slots.candidates, R_M)
    lane = lanes.lane_distance_m(xy.reshape(-1, 2), np.array([True]), np.array([0.25])).reshape(*xy.shape[:2], 1)
    return slot_margin_m(xy, lane, None, (3.5, 3.5), LANE_CLEARANCE_M)


def test_config_rejects_bad_values_naming_the_field():
    with pytest.raises(ConfigError, match="lane_m"):
        Clearances(lane_m=-0.1)
    with pytest.raises(ConfigError, match="trigger_distance_m"):
        LaneSlotConfig(trigger_distance_m=0.0)
    with pytest.raises(ConfigError, match="lane_slots"):
        PeopleConfig(lane_slots=0.5)


def test_a_lane_is_the_tracked_line_both_ways_and_outlives_a_stop():
    lanes = _lane_at_x(2.3, t_s=1.0)
    d = lanes.lane_distance_m(
        np.array([[2.8, 1.75], [2.3, -5.0], [2.55, 9.0]]), np.array([True]), np.array([0.25])
    )
    np.testing.assert_allclose(d[:, 0], [0.25, -0.25, 0.0], atol=1e-9)  # ahead and behind the walker alike
    lanes.update(np.array([[2.3, 2.9]]), 5.0, np.array([[0.0, 0.0]]))  # it stops
    assert lanes.known(5.0, LANE_MEMORY_S)[0]
    np.testing.assert_allclose(lanes.origin_m[0], [2.3, 1.0])  # a stopped walker does not move its lane
    memory = LANE_MEMORY_S
    assert not lanes.known(1.0 + memory + 0.1, memory)[0]


def test_candidates_keep_the_slot_spacing_and_start_with_the_papers_angles():
    cands = candidate_angles(BASE, 15.0)
    np.testing.assert_allclose(cands[0], wrap_rad(BASE))
    gaps = np.abs(wrap_rad(cands[:, 0] - cands[:, 1]))
    np.testing.assert_allclose(gaps, np.deg2rad(120.0), atol=1e-9)


def test_arcs_that_make_two_followers_meet_are_refused():
    assert arcs_keep_apart(BASE, np.deg2rad([60.0, 300.0]), np.deg2rad(60.0))  # each round its own side
    assert not arcs_keep_apart(BASE, np.deg2rad([240.0, 120.0]), np.deg2rad(60.0))  # a swap meets halfway


def test_slots_trailing_into_a_lane_turn_to_the_far_side_of_the_goal():
    slots = LaneSlots(BASE, CFG)
    lanes = _lane_at_x(2.3)  # the paper's E8_A lane, 0.5 m before the goal
    margins = _margins(slots, lanes)
    assert margins[0] < 0.0  # the paper's slots lie in the walker's way
    slots.choose(margins)
    target = candidate_slots_m(GOAL, slots.target_rad[None], R_M)[0]
    d = lanes.lane_distance_m(target, np.array([True]), np.array([0.25]))
    assert (d >= LANE_CLEARANCE_M).all()
    assert (target[:, 0] > GOAL[0]).all()  # both slots now beyond the goal, away from the lane
    travel = np.abs(wrap_rad(slots.target_rad - BASE))
    assert travel.max() <= np.deg2rad(90.0) + 1e-9  # each follower the short way round its own side
    for _ in range(200):
        angles = slots.advance(R_M, 1 / 24)
    np.testing.assert_allclose(wrap_rad(angles - slots.target_rad), 0.0, atol=1e-9)


def test_slots_clear_of_every_lane_are_kept():
    slots = LaneSlots(BASE, CFG)
    lanes = _lane_at_x(0.8)  # a walk far from the goal
    slots.choose(_margins(slots, lanes))
    np.testing.assert_allclose(slots.target_rad, BASE)


def test_the_approach_speed_is_limited_and_the_rest_of_the_motion_kept():
    normal = np.array([[[-1.0, 0.0]]] * 3)  # the person lies in +x of each drone
    dist = np.array([[0.5], [0.5], [2.0]])
    vel = np.array([[1.2, 0.5], [-0.8, 0.9], [1.2, 0.0]])
    out = limit_approach_speed(vel, dist, normal, np.array([0.6]), np.array([1.0]), braking_m_s2=1.5)
    np.testing.assert_allclose(out[0], [0.6, 0.5])  # approach capped, motion along the person kept
    np.testing.assert_allclose(out[1], vel[1])  # moving away is not limited
    ramp = np.sqrt(0.6**2 + 2 * 1.5 * 1.0)
    np.testing.assert_allclose(out[2], [min(1.2, ramp), 0.0])
    none = limit_approach_speed(vel, dist, normal, np.array([np.inf]), np.array([1.0]), braking_m_s2=1.5)
    np.testing.assert_allclose(none, vel)


def test_the_ramp_with_a_reaction_time_brakes_down_to_the_limit_at_the_radius():
    """A drone at the reaction ramp's speed that goes on for T and then brakes at a is at the limit at the
    radius; T = 0 is the plain braking ramp; the ramp is lower the longer T."""
    from impedance_diffusion.control.people.yielding import class_caps_m_s

    lim, radius, a = np.array([0.6]), np.array([1.0]), 1.5
    dist = np.array([[0.4], [1.0], [1.3], [2.5]])
    plain = class_caps_m_s(dist, lim, radius, a)
    np.testing.assert_allclose(plain[:, 0], np.sqrt(0.6**2 + 2 * a * np.maximum(dist[:, 0] - 1.0, 0)))
    for reaction_s in (0.45, 0.9):
        v = class_caps_m_s(dist, lim, radius, a, reaction_s)[:, 0]
        np.testing.assert_allclose(v[:2], 0.6)  # within the radius: the limit
        travelled = (v - 0.6) * reaction_s + (v**2 - 0.6**2) / (2 * a)
        np.testing.assert_allclose(travelled, np.maximum(dist[:, 0] - 1.0, 0.0), atol=1e-12)
        assert (v[2:] < plain[2:, 0]).all()
    assert np.isinf(class_caps_m_s(dist, np.array([np.inf]), radius, a, 0.9)).all()


def test_a_carried_velocity_is_taken_off_the_approach_allowed():
    """A drone that flies 0.3 m/s towards the person on top of its command may command 0.3 m/s less approach;
    carried away from the person allows no more than the cap; never a command to back off."""
    normal = np.array([[[-1.0, 0.0]]] * 3)  # the person lies in +x
    dist = np.full((3, 1), 0.5)
    vel = np.array([[1.2, 0.5], [1.2, 0.5], [1.2, 0.0]])
    carried = np.array([[0.3, 0.0], [-0.3, 0.0], [0.9, 0.0]])
    lim, radius = np.array([0.6]), np.array([1.0])
    out = limit_approach_speed(vel, dist, normal, lim, radius, braking_m_s2=1.5, carried_m_s=carried)
    np.testing.assert_allclose(out, [[0.3, 0.5], [0.6, 0.5], [0.0, 0.0]])


def test_a_drone_caught_between_a_walker_and_a_chair_comes_closer_to_the_chair():
    from impedance_diffusion.control.people import choose_safe_velocity, predicted_separation_m

    cfg = PeopleConfig()
    drone, desired = np.zeros(2), np.array([0.6, 0.0])
    # a walker coming up its lane 0.2 m to the drone's right, a chair's surface 0.15 m to its left (outward
    # normal +x) and two more 0.3 m above and below it: every way out that keeps 0.15 m from the chair is
    # in the walker's way
    walker, walker_v, radius = np.array([[0.45, -0.9]]), np.array([[0.0, 0.7]]), np.array([0.25])
    dist, normal = np.array([0.15, 0.3, 0.3]), np.array([[1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])
    v, yielded = choose_safe_velocity(
        drone, desired, walker, walker_v, radius, cfg, None, None, dist, normal, max_speed_m_s=1.0
    )
    assert yielded
    sep = predicted_separation_m(drone[None], v[None], walker, walker_v, radius, cfg.horizon_s)
    assert sep.min() >= 0.2 - 1e-3  # the separation from the walker does not shrink
    ahead = dist + normal @ v * STATIC_HORIZON_S
    assert (ahead >= STATIC_CLEARANCE_MIN_M - 1e-9).all()  # never into the chair
    assert (ahead < STATIC_CLEARANCE_M).any()  # but closer to it than the usual clearance


def test_the_approach_limit_never_pushes_a_drone_onto_another_obstacle():
    """Passing between a person ahead on the left and a pole on the right, at 1.2 m/s straight ahead (+x).

    The approach towards the person is 0.85 m/s; removing the excess along the person's normal would turn the
    drone right, onto the pole. The velocity is scaled down as a whole instead: direction kept, the person's
    0.6 m/s limit held, no approach towards the pole.
    """
    r = np.sqrt(0.5)
    vel = np.array([[1.2, 0.0]])
    dist = np.array([[0.3, 0.12]])  # person 0.3 m away, pole 0.12 m away (both within their radii)
    normal = np.array([[[-r, -r], [0.0, 1.0]]])  # outward normals at the drone: person's, pole's (pole at -y)
    limits, radii = np.array([0.6, 1.2]), np.array([1.0, 0.3])
    out = limit_approach_speed(vel, dist, normal, limits, radii, braking_m_s2=1.5)
    approach = -(out[:, None, :] * normal).sum(axis=2)[0]
    assert approach[0] == pytest.approx(0.6)  # the person's limit holds
    assert approach[1] <= 1e-12  # never towards the pole
    np.testing.assert_allclose(out, [[0.6 / r, 0.0]])  # straight on, slower
    # with the pole outside its radius the excess is removed along the person's normal, as before
    far = limit_approach_speed(vel, np.array([[0.3, 2.0]]), normal, limits, radii, braking_m_s2=1.5)
    excess = 1.2 * r - 0.6
    np.testing.assert_allclose(far, [[1.2 - excess * r, -excess * r]])
