"""One track per obstacle: its velocity, whether it walks, its lane (axis and ends), top speed and memory.

:class:`ObstacleTracks` is the one place an obstacle's motion is estimated; every stage reads it through the
step's view or the people model:

* **velocity**: the finite difference of the centres reported at successive control steps (``raw``, what the
  followers' look-ahead positions extrapolate), smoothed by an exponential filter (what the people layer
  predicts with). A source that tracks velocities itself (the camera tracker,
  :mod:`~impedance_diffusion.semantics.tracker`) passes them in, and they are used as they are, not
  differentiated again;
* **walking**: the smoothed speed exceeds :data:`MOVING_SPEED_M_S`;
* **lane**: the line through the centre where the obstacle was first seen walking, along its heading then;
  the position along that axis is followed, and where the velocity along it reverses (beyond
  :data:`AXIS_MOVING_SPEED_M_S`), that end of the walk is remembered. A lane is *known* for
  :data:`LANE_MEMORY_S` after its walker last moved (it outlives a turn or a pause); its top seen speed is kept;
* **predict** (:meth:`ObstacleTracks.predict_m`): constant velocity from the tracked state, reflected at the
  remembered ends (only the tracked history is used: nothing reads a walker's route).
"""

from __future__ import annotations

import numpy as np

#: An obstacle whose tracked speed exceeds this is a walker (m/s).
MOVING_SPEED_M_S = 0.10
#: Weight of the newest finite difference in the velocity filter (1: raw).
VELOCITY_SMOOTHING = 0.5
#: A walker's lane is remembered this long after the walker last moved (goal slots and gap acceptance), s.
LANE_MEMORY_S = 10.0
#: A walker's velocity along its axis counts as a direction (for remembering where it turns) above this
#: speed (m/s).
AXIS_MOVING_SPEED_M_S = 0.3


class ObstacleTracks:
    """Tracks of O obstacles from their reported centres (see the module docstring).

    Args:
        num_obstacles: O.
        smoothing: weight of the newest finite difference (:data:`VELOCITY_SMOOTHING`).

    Attributes:
        velocity_m_s: (O, 2) smoothed velocities.
        raw_velocity_m_s: (O, 2) the last finite difference (None before two samples).
        walking: (O,) bool, the walkers now.
        axis, origin_m: (O, 2) each lane's unit axis (zero: none yet) and a point of it.
        low_end_m, high_end_m: (O,) remembered ends along the axis (-inf / inf: not seen).
        last_moving_s: (O,) when each obstacle last walked.
        top_speed_m_s: (O,) its top tracked speed while walking.
    """

    def __init__(self, num_obstacles: int, smoothing: float = VELOCITY_SMOOTHING) -> None:
        self.num_obstacles, self.smoothing = num_obstacles, float(smoothing)
        self.reset()

    def reset(self) -> None:
        o = self.num_obstacles
        self.velocity_m_s = np.zeros((o, 2))
        self.raw_velocity_m_s: np.ndarray | None = None
        self.walking = np.zeros(o, dtype=bool)
        self.axis = np.zeros((o, 2))
        self.origin_m = np.zeros((o, 2))
        self.low_end_m = np.full(o, -np.inf)
        self.high_end_m = np.full(o, np.inf)
        self.last_moving_s = np.full(o, -np.inf)
        self.top_speed_m_s = np.zeros(o)
        self._sign = np.zeros(o)
        self._extent = np.zeros((o, 2))
        self._prev_xy: np.ndarray | None = None
        self._prev_t: float | None = None

    def update(self, centres_m: np.ndarray, t_s: float, velocity_m_s: np.ndarray | None = None) -> None:
        """Feed the (O, 2) centres at ``t_s`` (an older or repeated time changes no velocity).

        Args:
            centres_m: (O, 2) reported centres.
            t_s: their time.
            velocity_m_s: (O, 2) velocities tracked by the source (None: differentiate the centres).
        """
        xy = np.asarray(centres_m, float).reshape(-1, 2)
        if velocity_m_s is not None:
            self.velocity_m_s = np.asarray(velocity_m_s, float).reshape(-1, 2).copy()
            self.raw_velocity_m_s = self.velocity_m_s.copy()
        elif self._prev_xy is not None and self._prev_t is not None and t_s > self._prev_t:
            raw = (xy - self._prev_xy) / (t_s - self._prev_t)
            self.raw_velocity_m_s = raw
            a = 1.0 if not np.any(self.velocity_m_s) else self.smoothing
            self.velocity_m_s = a * raw + (1.0 - a) * self.velocity_m_s
        if self._prev_t is None or t_s > self._prev_t:
            self._prev_xy, self._prev_t = xy.copy(), float(t_s)
        v = self.velocity_m_s
        self.walking = np.hypot(v[:, 0], v[:, 1]) > MOVING_SPEED_M_S
        self._update_lanes(xy, v, self.walking, t_s)

    def _update_lanes(self, c: np.ndarray, v: np.ndarray, m: np.ndarray, t_s: float) -> None:
        """A walker's axis is its first tracked heading; when its velocity along the axis (beyond
        :data:`AXIS_MOVING_SPEED_M_S`) changes sign, the farthest point it reached the old way becomes an end."""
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
        turn = AXIS_MOVING_SPEED_M_S
        sign = np.where(along > turn, 1.0, np.where(along < -turn, -1.0, 0.0))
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

    def known(self, t_s: float, memory_s: float = LANE_MEMORY_S) -> np.ndarray:
        """(O,) bool: the obstacle has a lane (it walked within ``memory_s``)."""
        return np.any(self.axis, axis=1) & ((float(t_s) - self.last_moving_s) <= memory_s)

    def lane_distance_m(self, points_m: np.ndarray, which: np.ndarray, radius_m: np.ndarray) -> np.ndarray:
        """(S, L) surface distance of (S, 2) points from the L lanes ``which`` (footprint radius (L,)): the
        distance across the lane's line, less the radius (the footprint swept along the lane, both ways)."""
        p = np.asarray(points_m, float).reshape(-1, 2)[:, None, :] - self.origin_m[which][None]
        d = self.axis[which][None]
        across = np.abs(p[..., 0] * d[..., 1] - p[..., 1] * d[..., 0])
        return across - np.asarray(radius_m, float).reshape(1, -1)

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
        paused_speed_m_s: float = AXIS_MOVING_SPEED_M_S,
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
