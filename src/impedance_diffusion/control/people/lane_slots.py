"""Formation slots at the goal that keep clear of people's lanes: the swarm reconfigures before it settles.

The paper's formation puts follower ``j`` at ``x_L + R (cos theta_j, sin theta_j)`` with world-fixed angles;
with the default angles (120 and 240 degrees for two followers) the followers trail the leader, about
``R / 2`` before the goal. Where a person's walk passes near the goal those slots lie in the person's way,
and followers that yield to the person never settle. Near the goal the swarm therefore chooses the
orientation of its formation at the goal:

* **lanes**: the people model's tracks (:class:`~impedance_diffusion.control.people.tracks.ObstacleTracks`):
  each walker's lane is the line through the centre where it was first seen walking, along its heading then
  (both ways: a walker may turn back), remembered ``tracks.LANE_MEMORY_S`` after the walker last moved, so it
  outlives a turn or a pause;
* **candidates** (:func:`candidate_angles`): the paper's angle set rotated by every multiple of
  ``ROTATION_STEP_DEG`` and mirrored then rotated, so the slots keep their spacing; each follower goes to
  its slot of the candidate along the shorter arc around the leader, and a candidate whose arcs make two
  followers meet on the way is dropped;
* **margin** (:func:`slot_margin_m`): every slot around the goal must keep ``Clearances.lane_m`` from each
  lane (surface distance of the walker's footprint swept along its lane), ``STATIC_CLEARANCE_M`` from every
  other obstacle surface and ``WALL_CLEARANCE_M`` from the arena walls;
* **choice** (:class:`LaneSlots`): once the leader is on its last waypoint within ``trigger_distance_m`` of the
  goal and a lane is known, the current angles are kept while their margin holds; otherwise the feasible
  candidate with the least arc travel is taken (none feasible: the largest margin, if it beats the current
  one by ``SWITCH_GAIN_M``). The angles then move towards it at ``ARC_SPEED_M_S / R`` rad/s.

Without a known lane nothing changes (static scenes fly the paper's formation). The controller reports each
follower's slot of the turned formation as the paper's slot plus an offset (``ControlOutput.deflection_m``,
next to the impedance displacement), so the flight's success rule measures the slot the follower was sent to;
the formation-error metrics keep the paper's angles and count the turn as formation error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from impedance_diffusion.validation import check_bool, check_fields, check_positive
from impedance_diffusion.world.polyline import wrap_angle_rad as wrap_rad

#: Surface distance a goal slot keeps from every obstacle without a lane (m).
STATIC_CLEARANCE_M = 0.25
#: Distance a goal slot keeps from the arena walls (m).
WALL_CLEARANCE_M = 0.25
#: Speed of a slot along its arc while the formation turns (m/s).
ARC_SPEED_M_S = 0.4
#: Angle between two candidate orientations (deg).
ROTATION_STEP_DEG = 15.0
#: With no feasible candidate, a candidate replaces the current angles only when its margin is larger by this
#: much (m).
SWITCH_GAIN_M = 0.05


@dataclass(frozen=True)
class LaneSlotConfig:
    """Settings of the goal-slot choice (the lane clearance is ``Clearances.lane_m``; the rest are the module
    constants above).

    Attributes:
        enabled: choose the formation's orientation at the goal (False: the paper's fixed angles); default True.
        trigger_distance_m: the choice starts when the leader is on its last waypoint this close to the goal,
            m; default 1.5.
    """

    enabled: bool = True
    trigger_distance_m: float = 1.5

    def __post_init__(self) -> None:
        check_fields(self, check_bool, ("enabled",))
        check_fields(self, check_positive, ("trigger_distance_m",))


def candidate_angles(base_rad: np.ndarray, step_deg: float) -> np.ndarray:
    """(K, F) angle sets: ``base + phi`` and ``phi - base`` for ``phi`` in multiples of ``step_deg``.

    The first row is ``base`` itself.
    """
    b = np.asarray(base_rad, float).reshape(-1)
    phi = np.deg2rad(np.arange(0.0, 360.0, step_deg))
    out = np.concatenate([b[None] + phi[:, None], phi[:, None] - b[None]], axis=0)
    return wrap_rad(out)


def candidate_slots_m(goal_xy_m: np.ndarray, candidates_rad: np.ndarray, radius_m: float) -> np.ndarray:
    """(K, F, 2) slots around the (2,) goal of the (K, F) candidate angle sets on a circle of ``radius_m``."""
    c = np.asarray(candidates_rad, float)
    return np.asarray(goal_xy_m, float)[:2] + radius_m * np.stack([np.cos(c), np.sin(c)], axis=-1)


def arcs_keep_apart(current_rad: np.ndarray, target_rad: np.ndarray, min_gap_rad: float) -> bool:
    """Whether followers moving along their shorter arcs from ``current`` to ``target`` (F,) stay apart.

    The arcs are sampled at 21 fractions; at each, every two followers' angles must differ by at least
    ``min_gap_rad``.
    """
    c = np.asarray(current_rad, float).reshape(-1)
    if c.size < 2:
        return True
    travel = wrap_rad(np.asarray(target_rad, float).reshape(-1) - c)
    s = np.linspace(0.0, 1.0, 21)[:, None]
    a = c[None] + s * travel[None]  # (21, F)
    gap = np.abs(wrap_rad(a[:, :, None] - a[:, None, :]))
    iu = np.triu_indices(c.size, 1)
    return bool(gap[:, iu[0], iu[1]].min() >= min_gap_rad)


def slot_margin_m(
    slots_m: np.ndarray,
    lane_dist_m: np.ndarray | None,
    static_dist_m: np.ndarray | None,
    arena_size_m: tuple[float, float] | None,
    lane_clearance_m: float,
) -> np.ndarray:
    """(K,) smallest clearance excess of each candidate's slots (>= 0: every slot keeps every clearance).

    Args:
        slots_m: (K, F, 2) slot positions.
        lane_dist_m: (K, F, L) surface distances from the lanes (None: no lane).
        static_dist_m: (K, F, S) surface distances from the obstacles without a lane (None: none).
        arena_size_m: (width, height) of the arena (None: no walls).
        lane_clearance_m: surface distance a slot keeps from each lane (``Clearances.lane_m``).
    """
    k = slots_m.shape[0]
    margin = np.full(k, np.inf)
    if lane_dist_m is not None and lane_dist_m.size:
        margin = np.minimum(margin, (lane_dist_m - lane_clearance_m).min(axis=(1, 2)))
    if static_dist_m is not None and static_dist_m.size:
        margin = np.minimum(margin, (static_dist_m - STATIC_CLEARANCE_M).min(axis=(1, 2)))
    if arena_size_m is not None:
        w, h = arena_size_m
        x, y = slots_m[..., 0], slots_m[..., 1]
        walls = np.minimum(np.minimum(x, w - x), np.minimum(y, h - y))
        margin = np.minimum(margin, (walls - WALL_CLEARANCE_M).min(axis=1))
    return margin


class LaneSlots:
    """The formation angles in use: the paper's, or near the goal an orientation clear of people's lanes.

    Args:
        base_angles_rad: (F,) the scenario's formation angles.
        config: settings.
    """

    def __init__(self, base_angles_rad: np.ndarray, config: LaneSlotConfig) -> None:
        self.config = config
        self.base_rad = np.asarray(base_angles_rad, float).reshape(-1).copy()
        self.angles_rad = self.base_rad.copy()
        self.target_rad = self.base_rad.copy()
        self.active = False
        self._candidates = candidate_angles(self.base_rad, ROTATION_STEP_DEG)
        b = self.base_rad
        gaps = np.abs(wrap_rad(b[:, None] - b[None, :]))[np.triu_indices(b.size, 1)] if b.size > 1 else []
        self._min_gap_rad = 0.5 * float(np.min(gaps)) if len(gaps) else 0.0

    def reset(self) -> None:
        self.angles_rad = self.base_rad.copy()
        self.target_rad = self.base_rad.copy()
        self.active = False

    def choose(self, margins_m: np.ndarray) -> None:
        """Pick the target angles from the (K,) margins of :attr:`candidates` (see the module docstring)."""
        cands = self._candidates
        current = self._margin_of(self.target_rad, margins_m)
        if current is not None and current >= 0.0:
            return
        ok = np.array([arcs_keep_apart(self.angles_rad, c, self._min_gap_rad) for c in cands])
        travel = np.abs(wrap_rad(cands - self.angles_rad[None])).sum(axis=1)
        feasible = ok & (margins_m >= 0.0)
        if feasible.any():
            k = int(np.argmin(np.where(feasible, travel, np.inf)))
        elif ok.any():
            k = int(np.argmax(np.where(ok, margins_m, -np.inf)))
            if current is not None and margins_m[k] < current + SWITCH_GAIN_M:
                return
        else:
            return
        self.target_rad = cands[k].copy()

    def _margin_of(self, angles_rad: np.ndarray, margins_m: np.ndarray) -> float | None:
        match = np.abs(wrap_rad(self._candidates - angles_rad[None])).max(axis=1) < 1e-6
        return float(margins_m[match][0]) if match.any() else None

    @property
    def candidates(self) -> np.ndarray:
        """(K, F) candidate angle sets."""
        return self._candidates

    def advance(self, radius_m: float, dt_s: float) -> np.ndarray:
        """Move the angles in use towards the target along the shorter arcs; return them (F,)."""
        step = ARC_SPEED_M_S / max(float(radius_m), 1e-3) * dt_s
        travel = wrap_rad(self.target_rad - self.angles_rad)
        self.angles_rad = wrap_rad(self.angles_rad + np.clip(travel, -step, step))
        return self.angles_rad.copy()
