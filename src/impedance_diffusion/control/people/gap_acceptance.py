"""Gap acceptance: a drone that must cross a walker's lane waits outside it and crosses in a predicted gap.

A person walking at 1.4 m/s back and forth across the swarm's way is on any point of the way every 1.6 s.
A drone that edges into the lane while the person comes back is pushed out again by the yield check and
never gets across. With gap acceptance each drone decides *when* to cross:

* **lanes** (:class:`WalkerLanes`): the lane of a walker is the line through its tracked centre along the
  heading it was first seen walking; the walker's position along that axis is followed, and where its
  tracked velocity along the axis reverses, that end of its walk is remembered (only the tracked history is
  used: nothing reads a walker's route). A lane is kept ``yielding.LANE_MEMORY_S`` after its walker last
  moved;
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

Everything here is a pure function of arrays except :class:`WalkerLanes` (the tracked axes and ends) and
:class:`GapAcceptance` (which drones are committed to a crossing).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from impedance_diffusion.control.approach import limit_approach
from impedance_diffusion.control.drone import DroneModel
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
#: A walker's velocity along its axis counts as a direction (for remembering where it turns) above this
#: speed (m/s).
AXIS_MOVING_SPEED_M_S = 0.3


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


class WalkerLanes:
    """Each of O obstacles' lane axis, position along it and remembered turning ends (tracked history only).

    Args:
        num_obstacles: O.
    """

    def __init__(self, num_obstacles: int) -> None:
        self.axis = np.zeros((num_obstacles, 2))
        self.origin_m = np.zeros((num_obstacles, 2))
        self.low_end_m = np.full(num_obstacles, -np.inf)
        self.high_end_m = np.full(num_obstacles, np.inf)
        self.last_moving_s = np.full(num_obstacles, -np.inf)
        self.top_speed_m_s = np.zeros(num_obstacles)
        self._sign = np.zeros(num_obstacles)
        self._extent = np.zeros((num_obstacles, 2))

    def reset(self) -> None:
        self.__init__(self.axis.shape[0])

    def update(
        self,
        centres_m: np.ndarray,
        velocity_m_s: np.ndarray,
        moving: np.ndarray,
        t_s: float,
        turn_speed_m_s: float,
    ) -> None:
        """Feed the (O, 2) centres, (O, 2) tracked velocities and (O,) walker flags at time ``t_s``.

        A walker's axis is its first tracked heading; when its velocity along the axis (beyond
        ``turn_speed_m_s``) changes sign, the farthest point it reached in the old direction becomes an end.
        """
        c = np.asarray(centres_m, float).reshape(-1, 2)
        v = np.asarray(velocity_m_s, float).reshape(-1, 2)
        m = np.asarray(moving, bool).reshape(-1)
        new = m & ~np.any(self.axis, axis=1)
        if new.any():
            self.axis[new] = v[new] / np.maximum(np.hypot(v[new, 0], v[new, 1]), 1e-9)[:, None]
            self.origin_m[new] = c[new]
            s0 = ((c[new] - self.origin_m[new]) * self.axis[new]).sum(axis=1)
            self._extent[new] = s0[:, None]
        known = np.any(self.axis, axis=1)
        s = ((c - self.origin_m) * self.axis).sum(axis=1)
        self._extent[known, 0] = np.minimum(self._extent[known, 0], s[known])
        self._extent[known, 1] = np.maximum(self._extent[known, 1], s[known])
        along = (v * self.axis).sum(axis=1)
        sign = np.where(along > turn_speed_m_s, 1.0, np.where(along < -turn_speed_m_s, -1.0, 0.0))
        flipped = known & (sign != 0.0) & (self._sign != 0.0) & (sign != self._sign)
        for k in np.flatnonzero(flipped):
            if self._sign[k] > 0:  # it walked up the axis and turned: the highest point is an end
                self.high_end_m[k] = self._extent[k, 1]
                self._extent[k, 0] = s[k]
            else:
                self.low_end_m[k] = self._extent[k, 0]
                self._extent[k, 1] = s[k]
        self._sign = np.where(sign != 0.0, sign, self._sign)
        self.last_moving_s[m] = float(t_s)
        self.top_speed_m_s = np.maximum(self.top_speed_m_s, np.where(m, np.hypot(v[:, 0], v[:, 1]), 0.0))

    def known(self, t_s: float, memory_s: float) -> np.ndarray:
        """(O,) bool: the obstacle has a lane (it moved within ``memory_s``)."""
        return np.any(self.axis, axis=1) & ((float(t_s) - self.last_moving_s) <= memory_s)

    def predict_m(
        self,
        centres_m: np.ndarray,
        velocity_m_s: np.ndarray,
        times_s: np.ndarray,
        index: np.ndarray | None = None,
    ) -> np.ndarray:
        """(T, K, 2) predicted centres at the (T,) times: constant velocity, reflected at remembered ends.

        Along its axis a walker's predicted coordinate bounces between its remembered ends (an unknown end is
        open); across the axis it moves at constant velocity.

        Args:
            centres_m, velocity_m_s: (K, 2) the walkers' centres and velocities.
            times_s: (T,) times from now.
            index: (K,) which of the O obstacles each row is (None: all O, in order).
        """
        c = np.asarray(centres_m, float).reshape(-1, 2)
        v = np.asarray(velocity_m_s, float).reshape(-1, 2)
        k = np.arange(self.axis.shape[0]) if index is None else np.asarray(index, int).reshape(-1)
        axis, origin = self.axis[k], self.origin_m[k]
        t = np.asarray(times_s, float).reshape(-1, 1, 1)
        free = c[None] + v[None] * t  # (T, K, 2)
        s_now = ((c - origin) * axis).sum(axis=1)
        along = (v * axis).sum(axis=1)
        s = s_now[None] + along[None] * t[..., 0]  # (T, K)
        lo_raw, hi_raw = self.low_end_m[k][None], self.high_end_m[k][None]
        bounded = np.isfinite(lo_raw) & np.isfinite(hi_raw) & (hi_raw > lo_raw)
        lo, hi = np.where(np.isfinite(lo_raw), lo_raw, 0.0), np.where(np.isfinite(hi_raw), hi_raw, 0.0)
        span = np.where(bounded, hi - lo, 1.0)
        tri = np.abs((s - lo + 2 * span) % (2 * span) - span)  # triangle wave in [0, span], from lo
        folded = np.where(bounded, hi - tri, s)
        folded = np.where(~bounded & np.isfinite(hi_raw) & (s > hi), 2 * hi - s, folded)
        folded = np.where(~bounded & np.isfinite(lo_raw) & (folded < lo), 2 * lo - folded, folded)
        return free + (folded - s)[..., None] * axis[None]

    def predict_resuming_m(
        self,
        centres_m: np.ndarray,
        velocity_m_s: np.ndarray,
        times_s: np.ndarray,
        index: np.ndarray,
        paused_speed_m_s: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The tracked prediction plus, for each walker standing on its lane, the walks it may resume.

        A walker that paused (speed along its axis below ``paused_speed_m_s``; people stop at the ends of
        their walk and in between) may set off again at any moment: it is also predicted walking from now at
        its top seen speed, either way along its lane (reflected at its remembered ends).

        Returns:
            ``(predicted, rows)``: (T, H, 2) centres and (H,) the obstacle index of each hypothesis, H >= K.
        """
        c = np.asarray(centres_m, float).reshape(-1, 2)
        v = np.asarray(velocity_m_s, float).reshape(-1, 2)
        k = np.asarray(index, int).reshape(-1)
        along = (v * self.axis[k]).sum(axis=1)
        paused = np.abs(along) < paused_speed_m_s
        rows, cs, vs = [k], [c], [v]
        for sign in (1.0, -1.0):
            rows.append(k[paused])
            cs.append(c[paused])
            vs.append(sign * self.top_speed_m_s[k[paused], None] * self.axis[k[paused]])
        rows_all = np.concatenate(rows)
        return self.predict_m(np.concatenate(cs), np.concatenate(vs), times_s, rows_all), rows_all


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
        num_obstacles: O.
        num_drones: N.
        config: settings.
        accel_m_s2: acceleration assumed from rest to the crossing speed in the window check (the drone's
            braking deceleration, :class:`~impedance_diffusion.control.drone.DroneModel`).
        memory_s: a lane is kept this long after its walker last moved (``yielding.LANE_MEMORY_S``).
    """

    def __init__(
        self,
        num_obstacles: int,
        num_drones: int,
        config: GapAcceptanceConfig,
        accel_m_s2: float = DroneModel.braking_m_s2,
        memory_s: float = 10.0,
    ) -> None:
        self.config = config
        self.accel_m_s2, self.memory_s = accel_m_s2, memory_s
        self.lanes = WalkerLanes(num_obstacles)
        self.crossing = np.zeros(num_drones, dtype=bool)
        self.state = np.zeros(num_drones, dtype=int)

    def reset(self) -> None:
        self.lanes.reset()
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
        fast = self.lanes.top_speed_m_s >= cfg.min_walker_speed_m_s
        known = np.flatnonzero(self.lanes.known(t_s, self.memory_s) & fast)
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
                iv = band_interval(x[n], dest[n], centres[k], self.lanes.axis[k], half)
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
                predicted, rows = self.lanes.predict_resuming_m(
                    centres[known], vel[known], times, known, AXIS_MOVING_SPEED_M_S
                )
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
            axes = self.lanes.axis[known]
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
            a = self.lanes.axis[k]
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
            iv = band_interval(x_m, far, centres_m[k], self.lanes.axis[k], half)
            if iv is not None and iv[0] <= leave + 1e-9:
                leave = max(leave, iv[1])
        return x_m + (far - x_m) * leave if leave > 0.0 else end_m

    def observe(
        self, centres_m: np.ndarray, velocity_m_s: np.ndarray, moving: np.ndarray, t_s: float
    ) -> None:
        """Feed the tracked (O, 2) centres, (O, 2) velocities and (O,) walker flags (:meth:`WalkerLanes.update`)."""
        self.lanes.update(centres_m, velocity_m_s, moving, t_s, AXIS_MOVING_SPEED_M_S)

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
