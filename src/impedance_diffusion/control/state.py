"""What one step of the swarm controller returns (its input, the measured poses, is
:class:`impedance_diffusion.swarm_state.SwarmState`).

Drone index 0 is the leader; indices 1..N-1 are the followers, in the order of the scenario's formation
angles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: What a :class:`ControlEvent` reports, per drone: a yield to a person began or ended, a follower took or
#: left a grid path around what blocks it, a drone began to wait before a walker's lane or to cross it.
EVENT_KINDS = (
    "yield_started",
    "yield_ended",
    "escape_started",
    "escape_ended",
    "lane_wait_started",
    "lane_crossing_started",
)


@dataclass(frozen=True)
class ControlEvent:
    """Something that began or ended at this step for one drone.

    Attributes:
        kind: one of :data:`EVENT_KINDS`.
        drone: the drone's index (0: the leader).
    """

    kind: str
    drone: int


def transitions(kind: str, before: np.ndarray, now: np.ndarray, first: int = 0) -> list[ControlEvent]:
    """``<kind>_started`` / ``<kind>_ended`` events of the drones whose (D,) flag rose / fell (drone
    indices from ``first``); the flag of a kind that only starts (no ``<kind>_ended`` kind) reports its rises."""
    b, n = np.asarray(before, bool).reshape(-1), np.asarray(now, bool).reshape(-1)
    out = [ControlEvent(f"{kind}_started", first + int(i)) for i in np.flatnonzero(n & ~b)]
    if f"{kind}_ended" in EVENT_KINDS:
        out += [ControlEvent(f"{kind}_ended", first + int(i)) for i in np.flatnonzero(b & ~n)]
    return out


@dataclass(frozen=True)
class ControlOutput:
    """One step of the swarm controller.

    Attributes:
        setpoints_m: (N, 3) position setpoints, leader first.
        velocity_cmd_m_s: (2,) the leader's limited APF velocity command.
        leader_velocity_m_s: (3,) finite-difference leader velocity that drove the formation links.
        waypoint_index: index of the current temporary goal on the resampled path.
        waypoint_m: (2,) the temporary goal.
        active_obstacle: index of the obstacle nearest to the leader (-1 when there is none).
        active_class: that obstacle's class (the default class when there is none).
        separation_m: the formation radius R used this step.
        human_mode: (F,) bool, follower's formation link in the soft-obstacle set.
        deflection_m: (F, 2) obstacle-impedance displacement added to each follower target.
        pair_deflection_m: (F, O) magnitude of each follower--obstacle pair's displacement.
        goal_reached: the leader is within the goal tolerance of the goal.
        yielding: (N,) bool, the drone's command is a yield to a person (a follower's flag is kept from its
            last yield check while nobody walks).
        deflection_radius_m: (O,) each obstacle's deflection radius ``d_def`` (the metrics' "near" radius).
        setpoint_velocity_m_s: (N, 3) velocity feed-forward of each shaped setpoint (None: none).
        setpoint_accel_m_s2: (N, 3) acceleration feed-forward of each shaped setpoint (None: none).
        events: what began or ended at this step (:class:`ControlEvent`), the leader's first.
    """

    setpoints_m: np.ndarray
    velocity_cmd_m_s: np.ndarray
    leader_velocity_m_s: np.ndarray
    waypoint_index: int
    waypoint_m: np.ndarray
    active_obstacle: int
    active_class: str
    separation_m: float
    human_mode: np.ndarray
    deflection_m: np.ndarray
    pair_deflection_m: np.ndarray
    goal_reached: bool
    yielding: np.ndarray
    deflection_radius_m: np.ndarray
    setpoint_velocity_m_s: np.ndarray | None = None
    setpoint_accel_m_s2: np.ndarray | None = None
    events: tuple[ControlEvent, ...] = ()
