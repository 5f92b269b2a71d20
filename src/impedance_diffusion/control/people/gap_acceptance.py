"""Gap acceptance: a drone that must cross a walker's lane waits outside it and crosses in a predicted gap.

A person walking at 1.4 m/s back and forth across the swarm's way is on any point of the way every 1.6 s.
A drone that edges into the lane while the person comes back is pushed out again by the yield check and
never gets across. With gap acceptance each drone decides *when* to cross:

* **lanes**: the people model's tracks (:class:`~impedance_diffusion.control.people.tracks.ObstacleTracks`):
  the line through a walker's centre along the heading it was first seen walking, with the remembered ends
  of its walk, kept ``tracks.LANE_MEMORY_S`` after the walker last moved;
* **the swept band** of a lane: the strip of half-width ``radius + min_separation_m`` around the line, where
  a drone's centre comes closer than the required separation to the walker's footprint when the walker
  passes. A drone whose destination (the leader: the goal; a follower: its formation target) lies across
  the band or inside it *must cross*; it waits at ``standoff_m`` outside the band (never inside it). Only
  the lanes of walkers seen walking at least ``min_walker_speed_m_s`` count: a slower walker is outpaced by
  the drone and left to the yield check;
* **the window** (:func:`crossing_window_clear`): the crossing is accepted when the walkers' predicted
  positions keep ``min_separation_m +`` :data:`CLEARANCE_MARGIN_M` from the drone flying straight from where it is
  to the far side of the band (or to its destination, inside the band) at ``crossing_speed_m_s`` (after
  speeding up at the drone's braking deceleration), plus :data:`MARGIN_S` held at the end. The prediction is
  constant velocity from the tracked state, reflected at a remembered end of the walk (a walker seen to turn
  back there is expected to turn there again);
* **crossing**: once accepted, the drone flies at the crossing speed square across the lane (the shortest
  way through the band) to its far edge, then on to its destination. While it is still outside the band
  the window is checked again at every step (a walker turning back calls the crossing off); inside the
  band it is committed. The yield check, the stopping-trajectory check against the static
  obstacles and the target projections still apply after this layer: gap acceptance decides when a drone
  enters a lane, never how close it comes to anyone.

Everything here is a pure function of arrays except :class:`GapAcceptance` (which drones are committed to a
crossing).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from impedance_diffusion.control.approach import limit_approach
from impedance_diffusion.control.drone import DroneModel
from impedance_diffusion.control.people.tracks import ObstacleTracks
from impedance_diffusion.validation import check_bool, check_fields, check_non_negative, check_positive

#: Drone states reported by :meth:`GapAcceptance.decide`.
FREE, WAIT, CROSS = 0, 1, 2
#: The crossing window must keep this much more than the people layer's separation (m).
CLEARANCE_MARGIN_M = 0.03
#: The window must stay clear this long after the crossing ends (s).
MARGIN_S = 0.3
#: Time step of the window check (s).
SAMPLE_S = 0.05


#: A waiting drone keeps this far outside the swept band (m).
STANDOFF_M = 0.10


@dataclass(frozen=True)
class GapAcceptanceConfig:
    """Settings of gap acceptance (its stand-off and direction threshold are the module constants above).

    Attributes:
        enabled: decide when each drone crosses a walker's lane (False: drones cross whenever their command
            takes them there); default True.
        crossing_speed_m_s: speed a crossing is flown at (and assumed in the window check), m/s; default 0.8.
            0.8: a crossing square to a lane closes on the walker, whose approach limit (0.6 m/s within 1.0 m)
            holds the drone below 1.0 m/s; assuming 1.0 left followers stalled in the band when the walker
            came back (E8_B at 1.4 m/s: 2 of 5 runs touched the walker), 0.6 waits so long that E7 crossings
            time out.
        min_walker_speed_m_s: only the lanes of walkers seen walking at least this fast are waited for (a
            slower walker is left to the yield check: a drone outpaces it), m/s; default 1.2.
    """

    enabled: bool = True
    crossing_speed_m_s: float = 0.8
    min_walker_speed_m_s: float = 1.2

    def __post_init__(self) -> None:
        check_fields(self, check_bool, ("enabled",))
        check_fields(self, check_positive, ("crossing_speed_m_s",))
        check_fields(self, check_non_negative, ("min_walker_speed_m_s",))


def crossing_window_clear(
    start_m: np.ndarray,
    end_m: np.ndarray,
    predicted_m: np.ndarray,
    radius_m: np.ndarray,
    times_s: np.ndarray,
    speed_m_s: float,
    accel_m_s2: float,
    required_m: float,
) -> bool:
    """Whether a straight crossing keeps the required separation from every walker's predicted position.

    The drone leaves ``start_m`` (2,) from rest, speeds up at ``accel_m_s2`` to ``speed_m_s`` and flies
    straight to ``end_m`` (2,), where it stays.

    Args:
        predicted_m: (T, P, 2) predicted walker centres at the (T,) ``times_s`` (from 0).
        radius_m: (P,) footprint radii.
        required_m: separation (centre to footprint) asked at every sample.

    Returns:
        True when every sample keeps ``required_m``.
    """
    p = np.asarray(predicted_m, float)
    if p.size == 0:
        return True
    a, b = np.asarray(start_m, float)[:2], np.asarray(end_m, float)[:2]
    length = float(np.hypot(*(b - a)))
    t = np.asarray(times_s, float).reshape(-1)
    t_up = speed_m_s / accel_m_s2
    s = np.where(t < t_up, 0.5 * accel_m_s2 * t**2, 0.5 * speed_m_s * t_up + speed_m_s * (t - t_up))
    u = (b - a) / max(length, 1e-9)
    drone = a + np.minimum(s, length)[:, None] * u  # (T, 2)
    gap = np.hypot(*(drone[:, None, :] - p).transpose(2, 0, 1)) - np.asarray(radius_m, float)[None]
    return bool(gap.min() >= required_m)


def crossing_time_s(length_m: float, speed_m_s: float, accel_m_s2: float) -> float:
    """Time to fly ``length_m`` from rest, speeding up at ``accel_m_s2`` to ``speed_m_s``."""
    t_up = speed_m_s / accel_m_s2
    ramp = 0.5 * speed_m_s * t_up
    if length_m <= ramp:
        return float(np.sqrt(2.0 * length_m / accel_m_s2))
    return float(t_up + (length_m - ramp) / speed_m_s)


def band_interval(
    start_m: np.ndarray, dest_m: np.ndarray, point_m: np.ndarray, axis: np.ndarray, half_width_m: float
) -> tuple[float, float] | None:
    """Where the segment from ``start_m`` to ``dest_m`` is inside the band ``|offset| < half_width_m`` of a line.

    Args:
        start_m, dest_m: (2,) the segment's ends.
        point_m, axis: (2,) a point of the line and its unit direction.
        half_width_m: half-width of the band.

    Returns:
        ``(enter, leave)`` fractions of the segment (0: start, 1: destination; clipped to [0, 1]), or None
        when the segment does not touch the band.
    """
    off0 = float(axis[0] * (start_m[1] - point_m[1]) - axis[1] * (start_m[0] - point_m[0]))
    off1 = float(axis[0] * (dest_m[1] - point_m[1]) - axis[1] * (dest_m[0] - point_m[0]))
    d = off1 - off0
    if abs(d) < 1e-9:
        return (0.0, 1.0) if abs(off0) < half_width_m else None
    f1, f2 = sorted(((half_width_m - off0) / d, (-half_width_m - off0) / d))
    lo, hi = max(f1, 0.0), min(f2, 1.0)
    return (lo, hi) if lo < hi else None


class GapAcceptance:
    """Which of N drones wait before a lane, cross it, or fly freely (see the module docstring).

    Args:
        tracks: the people model's tracks (lanes, their ends and top speeds).
        num_drones: N.
        config: settings.
        accel_m_s2: acceleration assumed from rest to the crossing speed in the window check (the drone's
            braking deceleration, :class:`~impedance_diffusion.control.drone.DroneModel`).
    """

    def __init__(
        self,
        tracks: ObstacleTracks,
        num_drones: int,
        config: GapAcceptanceConfig,
        accel_m_s2: float = DroneModel.braking_m_s2,
    ) -> None:
        self.config = config
        self.accel_m_s2 = accel_m_s2
        self.tracks = tracks
        self.crossing = np.zeros(num_drones, dtype=bool)
        self.state = np.zeros(num_drones, dtype=int)

    def reset(self) -> None:
        self.crossing[:] = False
        self.state[:] = FREE

    def decide(
        self,
        drones_m: np.ndarray,
        dest_m: np.ndarray,
        centres_m: np.ndarray,
        velocity_m_s: np.ndarray,
        radius_m: np.ndarray,
        min_separation_m: float,
        t_s: float,
        first: int = 0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Each drone's state and the point it may fly to.

        Args:
            drones_m: (N, 2) drone positions; dest_m: (N, 2) where each is going.
            centres_m, velocity_m_s: (O, 2) every obstacle's centre and tracked velocity.
            radius_m: (O,) footprint radii.
            min_separation_m: the people layer's separation (centre to footprint).
            t_s: time now.
            first: index of the first of these drones among the N (the leader and the followers are decided
                at different points of the control step).

        Returns:
            ``(state, point)``: (N,) :data:`FREE`, :data:`WAIT` or :data:`CROSS` and (N, 2) points: for a
            waiting drone where it waits (outside the band, on its way), for a crossing one the end of the
            crossing, for a free one its destination.
        """
        cfg = self.config
        x = np.asarray(drones_m, float).reshape(-1, 2)
        dest = np.asarray(dest_m, float).reshape(-1, 2)
        state = np.full(x.shape[0], FREE)
        point = dest.copy()
        fast = self.tracks.top_speed_m_s >= cfg.min_walker_speed_m_s
        known = np.flatnonzero(self.tracks.known(t_s) & fast)
        crossing = self.crossing[first : first + x.shape[0]]  # a view: the commitments are kept here
        if known.size == 0:
            crossing[:] = False
            self.state[first : first + x.shape[0]] = state
            return state, point
        centres = np.asarray(centres_m, float).reshape(-1, 2)
        vel = np.asarray(velocity_m_s, float).reshape(-1, 2)
        radius = np.asarray(radius_m, float).reshape(-1)
        required = min_separation_m + CLEARANCE_MARGIN_M
        for n in range(x.shape[0]):
            length = float(np.hypot(*(dest[n] - x[n])))
            if length < 1e-6:
                crossing[n] = False
                continue
            # The first stretch of the way inside a band (with the standoff), merging bands that overlap.
            spans = []
            for k in known:
                half = radius[k] + min_separation_m + STANDOFF_M
                iv = band_interval(x[n], dest[n], centres[k], self.tracks.axis[k], half)
                if iv is not None:
                    spans.append(iv)
            if not spans:
                crossing[n] = False
                continue
            spans.sort()
            enter, leave = spans[0]
            for lo, hi in spans[1:]:
                if lo <= leave + 1e-9:
                    leave = max(leave, hi)
            end = x[n] + (dest[n] - x[n]) * leave  # a destination inside the band is waited for too
            if leave < 1.0 - 1e-9:  # across the lane the short way, then on
                end = self._square_end_m(x[n], end, known, centres, radius, min_separation_m)
            inside = enter <= 1e-9

            def clear(to_m: np.ndarray, start_m: np.ndarray = x[n]) -> bool:
                dist = float(np.hypot(*(to_m - start_m)))
                dur = crossing_time_s(dist, cfg.crossing_speed_m_s, self.accel_m_s2) + MARGIN_S
                times = np.arange(0.0, dur + SAMPLE_S, SAMPLE_S)
                predicted, rows = self.tracks.predict_resuming_m(centres[known], vel[known], times, known)
                return crossing_window_clear(
                    start_m,
                    to_m,
                    predicted,
                    radius[rows],
                    times,
                    cfg.crossing_speed_m_s,
                    self.accel_m_s2,
                    required,
                )

            rel = x[n][None] - centres[known]
            axes = self.tracks.axis[known]
            off = np.abs(axes[:, 0] * rel[:, 1] - axes[:, 1] * rel[:, 0]) - radius[known]
            in_band = bool((off < min_separation_m).any())
            through = leave < 1.0 - 1e-9  # across the band (not into it, to a destination inside)
            if not crossing[n] or (through and not in_band):  # a crossing holds inside the band
                crossing[n] = clear(end)
            if crossing[n]:
                state[n], point[n] = CROSS, end
            elif inside:  # in the standoff strip: hold here; pushed into the band: the yield check's business
                if not in_band:
                    state[n], point[n] = WAIT, x[n]
            else:
                state[n], point[n] = WAIT, x[n] + (dest[n] - x[n]) * enter
        self.state[first : first + x.shape[0]] = state
        return state, point

    def _square_end_m(
        self,
        x_m: np.ndarray,
        end_m: np.ndarray,
        known: np.ndarray,
        centres_m: np.ndarray,
        radius_m: np.ndarray,
        min_separation_m: float,
    ) -> np.ndarray:
        """(2,) the far edge of the bands reached from ``x_m`` square to the first lane crossed, on the side
        of ``end_m`` (the end along the way, ``end_m``, where that misses the bands)."""
        rel = end_m - x_m
        axis = None
        best = np.inf
        for k in known:
            a = self.tracks.axis[k]
            off = abs(a[0] * (x_m[1] - centres_m[k][1]) - a[1] * (x_m[0] - centres_m[k][0]))
            if off < best:
                best, axis = off, a
        if axis is None:
            return end_m
        nrm = np.array([-axis[1], axis[0]])
        nrm = nrm if float(nrm @ rel) >= 0.0 else -nrm
        far = x_m + nrm * 4.0
        leave = 0.0
        for k in known:
            half = radius_m[k] + min_separation_m + STANDOFF_M
            iv = band_interval(x_m, far, centres_m[k], self.tracks.axis[k], half)
            if iv is not None and iv[0] <= leave + 1e-9:
                leave = max(leave, iv[1])
        return x_m + (far - x_m) * leave if leave > 0.0 else end_m

    def velocities_m_s(
        self,
        drones_m: np.ndarray,
        dest_m: np.ndarray,
        velocity_m_s: np.ndarray,
        walkers: tuple[np.ndarray, np.ndarray, np.ndarray],
        min_separation_m: float,
        braking_m_s2: float,
        t_s: float,
        first: int = 0,
        replace_crossing: bool = False,
    ) -> np.ndarray:
        """(N, 2) commanded velocities after the decision (:meth:`decide`).

        A waiting drone's velocity towards its wait point is at most what stops there at ``braking_m_s2``
        (:func:`hold_velocity_m_s`); a crossing drone gets at least ``crossing_speed_m_s`` towards the end of
        its crossing (at most what stops there, when the end is its destination), or with
        ``replace_crossing`` exactly that velocity (a follower's target read as a velocity points at its slot,
        however far: it is flown at the crossing speed instead); a free drone keeps its velocity.

        Args:
            drones_m, dest_m: (N, 2) positions and destinations; velocity_m_s: (N, 2) the commands so far.
            walkers: every obstacle's (O, 2) centres, (O, 2) tracked velocities and (O,) radii.
            min_separation_m, t_s, first: as :meth:`decide`.
            braking_m_s2: deceleration of a stop.
        """
        x = np.asarray(drones_m, float).reshape(-1, 2)
        dest = np.asarray(dest_m, float).reshape(-1, 2)
        v = np.asarray(velocity_m_s, float).reshape(-1, 2).copy()
        state, point = self.decide(x, dest, *walkers, min_separation_m, t_s, first)
        for n in np.flatnonzero(state == WAIT):
            v[n] = hold_velocity_m_s(x[n], point[n], v[n], braking_m_s2)
        for n in np.flatnonzero(state == CROSS):
            to = point[n] - x[n]
            d = float(np.hypot(*to))
            if d < 1e-6:
                continue
            u = to / d
            speed = self.config.crossing_speed_m_s
            if float(np.hypot(*(dest[n] - point[n]))) < 1e-6:  # the crossing ends at the destination
                speed = min(speed, float(np.sqrt(2.0 * braking_m_s2 * d)))
            if replace_crossing:
                v[n] = speed * u
            else:
                v[n] += max(0.0, speed - float(v[n] @ u)) * u
        return v


def hold_velocity_m_s(
    drone_m: np.ndarray, wait_m: np.ndarray, velocity_m_s: np.ndarray, braking_m_s2: float
) -> np.ndarray:
    """(2,) the velocity ``velocity_m_s`` with its component towards ``wait_m`` at most what stops there.

    The component along the direction to the wait point is limited to ``sqrt(2 a d)`` (``d``: the distance
    left); a drone at the wait point keeps only motion away from it.
    """
    v = np.asarray(velocity_m_s, float)[:2].copy()
    to = np.asarray(wait_m, float)[:2] - np.asarray(drone_m, float)[:2]
    d = float(np.hypot(*to))
    if d < 1e-6:
        return np.zeros(2)
    return limit_approach(v, -to / d, float(np.sqrt(2.0 * braking_m_s2 * d)))
