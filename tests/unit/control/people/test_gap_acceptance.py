"""Gap acceptance: wait outside a walker's lane while the prediction closes the gap, cross when it opens."""

from __future__ import annotations

import numpy as np
import pytest

from impedance_diffusion.control.people.gap_acceptance import (
    CROSS,
    FREE,
    WAIT,
    GapAcceptance,
    GapAcceptanceConfig,
    band_interval,
    crossing_time_s,
    crossing_window_clear,
    hold_velocity_m_s,
)
from impedance_diffusion.control.people.tracks import ObstacleTracks
from impedance_diffusion.errors import ImpedanceDiffusionError

RADIUS = np.array([0.25])
SEP = 0.30
DT = 0.05


def _tracked(gaps: GapAcceptance, y0: float, vy: float, steps: int = 6) -> float:
    """Feed a walker on the lane x = 2 walking along y at ``vy`` from ``y0``; return the time of the last step."""
    t = 0.0
    for k in range(steps):
        t = k * DT
        gaps.tracks.update(np.array([[2.0, y0 + vy * t]]), t, np.array([[0.0, vy]]))
    return t


def _decide(gaps: GapAcceptance, drone, dest, walker_xy, walker_v, t):
    return gaps.decide(
        np.array([drone]), np.array([dest]), np.array([walker_xy]), np.array([walker_v]), RADIUS, SEP, t
    )


def test_a_drone_waits_outside_the_band_while_a_walker_approaches_its_crossing():
    gaps = GapAcceptance(ObstacleTracks(1), 1, GapAcceptanceConfig(enabled=True))
    t = _tracked(gaps, 4.0, -1.4)  # coming down towards y = 3
    walker = (2.0, 4.0 - 1.4 * t)
    state, point = _decide(gaps, (1.2, 3.0), (3.4, 3.0), walker, (0.0, -1.4), t)
    assert state[0] == WAIT
    half = 0.25 + SEP
    assert point[0, 0] == pytest.approx(2.0 - half - 0.1)  # at the standoff, never inside the swept band
    # the same drone farther back: by the time it is at the lane the walker has gone by, so it may go on
    later = GapAcceptance(ObstacleTracks(1), 1, GapAcceptanceConfig(enabled=True))
    t = _tracked(later, 4.0, -1.4)
    state, _ = _decide(later, (0.3, 3.0), (3.4, 3.0), walker, (0.0, -1.4), t)
    assert state[0] == CROSS


def test_a_drone_crosses_when_the_walker_has_passed_and_the_window_is_clear():
    gaps = GapAcceptance(ObstacleTracks(1), 1, GapAcceptanceConfig(enabled=True))
    t = _tracked(gaps, 2.4, -1.4)  # already below y = 3 and walking away
    walker = (2.0, 2.4 - 1.4 * t)
    state, point = _decide(gaps, (1.3, 3.0), (3.4, 3.0), walker, (0.0, -1.4), t)
    assert state[0] == CROSS
    assert point[0, 0] == pytest.approx(2.0 + 0.25 + SEP + 0.1)  # the far edge of the band, square across
    # committed: the next step keeps crossing even though the walker has not moved on
    state, _ = _decide(gaps, (1.6, 3.0), (3.4, 3.0), walker, (0.0, -1.4), t + DT)
    assert state[0] == CROSS


def test_a_drone_whose_way_misses_the_lanes_flies_freely():
    gaps = GapAcceptance(ObstacleTracks(1), 1, GapAcceptanceConfig(enabled=True))
    t = _tracked(gaps, 4.0, -1.4)
    state, point = _decide(gaps, (0.5, 3.0), (1.2, 3.5), (2.0, 3.8), (0.0, -1.4), t)
    assert state[0] == FREE
    np.testing.assert_allclose(point[0], (1.2, 3.5))


def test_a_walker_seen_turning_back_is_predicted_to_turn_there_again():
    lanes = ObstacleTracks(1)
    t, y, v = 0.0, 3.0, -1.4
    for _ in range(200):  # walks down to y = 1 and back up: the low end is remembered
        lanes.update(np.array([[2.0, y]]), t, np.array([[0.0, v]]))
        t, y = t + DT, y + v * DT
        if y <= 1.0:
            v = 1.4
        if y >= 2.0 and v > 0:
            break
    going_down = lanes.predict_m(np.array([[2.0, 1.5]]), np.array([[0.0, -1.4]]), np.array([0.0, 1.0]))
    assert going_down[1, 0, 1] > 1.0 - 0.05  # reflected at the end, not walking on to y = 0.1
    assert going_down[1, 0, 1] == pytest.approx(1.0 + (1.4 - 0.5), abs=0.1)


def test_the_window_check_against_a_walker_coming_and_going():
    times = np.arange(0.0, 2.0, DT)
    towards = np.stack([np.full_like(times, 2.0), 4.0 - 1.4 * times], axis=1)[:, None, :]
    away = np.stack([np.full_like(times, 2.0), 2.2 - 1.4 * times], axis=1)[:, None, :]
    start, end = np.array([1.3, 3.0]), np.array([2.7, 3.0])
    assert not crossing_window_clear(start, end, towards, RADIUS, times, 1.0, 2.0, SEP)
    assert crossing_window_clear(start, end, away, RADIUS, times, 1.0, 2.0, SEP)


def test_band_interval_and_crossing_time():
    iv = band_interval(
        np.array([0.0, 0.0]), np.array([4.0, 0.0]), np.array([2.0, 5.0]), np.array([0.0, 1.0]), 0.5
    )
    assert iv == pytest.approx((0.375, 0.625))
    short = band_interval(
        np.array([0.0, 0.0]), np.array([1.0, 0.0]), np.array([2.0, 5.0]), np.array([0.0, 1.0]), 0.5
    )
    assert short is None
    assert crossing_time_s(1.25, 1.0, 2.0) == pytest.approx(0.5 + 1.0)  # 0.25 m speeding up, 1 m at speed


def test_a_hold_stops_at_the_wait_point():
    v = hold_velocity_m_s(np.array([0.0, 0.0]), np.array([0.06, 0.0]), np.array([1.0, 0.3]), 1.5)
    assert v[0] == pytest.approx(np.sqrt(2 * 1.5 * 0.06))
    assert v[1] == pytest.approx(0.3)  # motion along the lane is kept


def test_the_config_names_a_bad_field():
    with pytest.raises(ImpedanceDiffusionError, match="crossing_speed_m_s"):
        GapAcceptanceConfig(crossing_speed_m_s=0.0)


def test_a_slow_walkers_lane_is_left_to_the_yield_check():
    gaps = GapAcceptance(
        ObstacleTracks(1), 1, GapAcceptanceConfig(enabled=True)
    )  # min_walker_speed_m_s = 1.2
    t = _tracked(gaps, 3.4, -0.7)  # coming down at 0.7 m/s: a drone outpaces it
    state, _ = _decide(gaps, (1.2, 3.0), (3.4, 3.0), (2.0, 3.4 - 0.7 * t), (0.0, -0.7), t)
    assert state[0] == FREE


def test_a_crossing_not_yet_in_the_band_is_called_off_when_the_walker_comes_back():
    gaps = GapAcceptance(ObstacleTracks(1), 1, GapAcceptanceConfig(enabled=True))
    t = _tracked(gaps, 2.4, -1.4)
    state, _ = _decide(gaps, (1.3, 3.0), (3.4, 3.0), (2.0, 2.4 - 1.4 * t), (0.0, -1.4), t)
    assert state[0] == CROSS
    # still before the band, the walker now walking back up towards y = 3: wait again
    state, point = _decide(gaps, (1.3, 3.0), (3.4, 3.0), (2.0, 2.6), (0.0, 1.4), t + DT)
    assert state[0] == WAIT
    assert point[0, 0] <= 2.0 - 0.25 - SEP


def test_a_walker_standing_on_its_lane_may_set_off_again_either_way():
    lanes = ObstacleTracks(2)
    for k in range(6):  # obstacle 1 walks along y at 1.4 m/s; obstacle 0 never moves
        t = k * DT
        lanes.update(np.array([[0.0, 0.0], [2.0, 1.0 + 1.4 * t]]), t, np.array([[0.0, 0.0], [0.0, 1.4]]))
    times = np.array([0.0, 1.0])
    idx = np.array([1])
    walking, rows = lanes.predict_resuming_m(np.array([[2.0, 2.0]]), np.array([[0.0, 1.4]]), times, idx, 0.3)
    assert rows.tolist() == [1]  # walking: its own prediction only
    assert walking[1, 0, 1] == pytest.approx(3.4)
    paused, rows = lanes.predict_resuming_m(np.array([[2.0, 2.0]]), np.array([[0.0, 0.0]]), times, idx, 0.3)
    assert rows.tolist() == [1, 1, 1]  # standing, and setting off up or down the lane at its top speed
    np.testing.assert_allclose(sorted(paused[1, :, 1]), [0.6, 2.0, 3.4], atol=1e-9)
    # the rows are the walker's own lane data, whatever its index among the obstacles
    np.testing.assert_allclose(
        lanes.predict_m(np.array([[2.0, 2.0]]), np.array([[0.0, 1.4]]), times, idx)[1, 0], (2.0, 3.4)
    )


def test_a_crossing_is_refused_while_a_fast_walker_stands_just_beside_the_way():
    gaps = GapAcceptance(ObstacleTracks(1), 1, GapAcceptanceConfig(enabled=True))
    t = _tracked(gaps, 4.6, -1.4, steps=8)  # seen walking down at 1.4 m/s
    standing = (2.0, 3.6)  # now stopped 0.6 m up the lane from the crossing at y = 3
    state, _ = _decide(gaps, (1.2, 3.0), (3.4, 3.0), standing, (0.0, 0.0), t + DT)
    assert state[0] == WAIT
    far = (2.0, 7.5)  # stopped far up the lane: it cannot reach the crossing in time
    state, _ = _decide(gaps, (1.2, 3.0), (3.4, 3.0), far, (0.0, 0.0), t + 2 * DT)
    assert state[0] == CROSS
