"""The step's events: what began or ended, per drone, read by the flight loop from the output alone."""

import numpy as np

from impedance_diffusion.control.state import EVENT_KINDS, ControlEvent, transitions


def test_a_rising_flag_starts_and_a_falling_flag_ends_naming_the_drone():
    events = transitions("yield", np.array([False, True, False]), np.array([True, False, False]))
    assert events == [ControlEvent("yield_started", 0), ControlEvent("yield_ended", 1)]
    assert transitions("yield", np.ones(3, bool), np.ones(3, bool)) == []


def test_follower_flags_are_numbered_from_the_first_follower():
    events = transitions("escape", np.array([False, False]), np.array([False, True]), first=1)
    assert events == [ControlEvent("escape_started", 2)]


def test_a_kind_that_only_starts_reports_its_rises():
    before, now = np.array([True, False]), np.array([False, True])
    assert transitions("lane_wait", before, now) == [ControlEvent("lane_wait_started", 1)]
    assert all(e.kind in EVENT_KINDS for e in transitions("yield", before, now))
