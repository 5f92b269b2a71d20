"""Setpoint shaping: the last stage of every drone's chain turns its target into a setpoint a drone can fly.

Each drone's shaped setpoint ``p`` moves with a velocity ``v`` and an acceleration ``a`` (the feed-forward
sent with it) bounded by :class:`ShapingConfig`: ``|v| <= max_speed_m_s``, ``|a| <= max_accel_m_s2``. One step
of period ``dt`` (per drone, horizontally; the altitude is the controller's constant):

1. the error ``e`` to the target and the distance left once this step's travel at the current velocity is
   counted, ``d = |e| - max((v - u) . e_hat, 0) dt / 2``;
2. the wanted velocity ``u + e_hat * min(sqrt(h^2 + 2 a_max d) - h, d / dt)``, ``h = a_max dt / 2``: the
   fastest from which the setpoint still stops at the target at ``max_accel_m_s2``, and no faster than
   arriving in one step (it passes a target that stops by under a millimetre, and tracks one moving at
   speed ``w`` about ``w^2 / (2 a_max)`` behind); capped at ``max_speed_m_s``.
   ``u`` is the velocity the target is carried at (then ``v - u`` is braked, see
   :meth:`SetpointShaper.shape`): for the leader the target's own velocity, for a follower the leader's
   shaped velocity (its slot moves with the leader; zero while it yields to a person), so a follower on its
   slot does not trail it by the braking distance;
3. ``a``: the change to it in one step, capped at ``max_accel_m_s2``; ``v' = v + a dt`` (a convex combination of
   two velocities within the cap, so within it too) and ``p' = p + v dt + a dt^2 / 2``.

So two consecutive setpoints of a drone differ by at most ``max_speed_m_s dt + max_accel_m_s2 dt^2 / 2``
(:meth:`ShapingConfig.max_step_m`). Shaping lags a target that jumps, and a lagging setpoint may cut into an
obstacle's clearance band that the chain's projections kept the target out of; the clearance check that
follows puts it back at least ``min(clearance_m, the target's own distance)`` from every obstacle surface
(along the obstacle's normal), with the step capped at the same bound, and drops the velocity's component
towards the obstacle (the acceleration sent as feed-forward stays capped). The state (previous setpoint, velocity) is
per drone and reset with the controller, from the measured positions at rest. Disabled (the default,
``ShapingConfig(enabled=False)``), the targets are sent as they are, without feed-forward.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from impedance_diffusion.control.followers.stages import FollowerStep
from impedance_diffusion.control.leader.stages import LeaderStep
from impedance_diffusion.control.view import StepView
from impedance_diffusion.validation import check_fields, check_non_negative, check_positive


@dataclass(frozen=True)
class ShapingConfig:
    """Limits of the shaped setpoints.

    Attributes:
        enabled: shape the setpoints (False, the default: the chains' targets are sent as they are, without
            feed-forward). Off by default for now: shaped, the paper campaign on A* plans keeps 100/100 with no
            contact and every step within the bound (0.93 m -> 0.087 m), but yields and escapes are slowed to
            the limits and two walking-people tests touch a person by about 1 mm (docs/benchmarks.md).
        max_speed_m_s: speed bound of a setpoint, m/s (2.0; a Crazyflie flies it with margin).
        max_accel_m_s2: acceleration bound of a setpoint, m/s^2 (4.5, the leader's command limit).
        clearance_m: surface distance from every obstacle a shaped setpoint is kept at (when its target is at
            least that far), m (0.15, the followers' target clearance; 0 turns the check off).
    """

    enabled: bool = False
    max_speed_m_s: float = 2.0
    max_accel_m_s2: float = 4.5
    clearance_m: float = 0.15

    def __post_init__(self) -> None:
        check_fields(self, check_positive, ("max_speed_m_s", "max_accel_m_s2"))
        check_fields(self, check_non_negative, ("clearance_m",))

    def max_step_m(self, dt_s: float) -> float:
        """Largest distance between two consecutive shaped setpoints at period ``dt_s``: v dt + a dt^2 / 2."""
        return self.max_speed_m_s * dt_s + 0.5 * self.max_accel_m_s2 * dt_s * dt_s


def _clip_norm(vectors: np.ndarray, limit: float) -> np.ndarray:
    """(S, 2) rows scaled down to norm ``limit`` where longer."""
    norm = np.linalg.norm(vectors, axis=1, keepdims=True)
    return vectors * np.minimum(1.0, limit / np.maximum(norm, 1e-12))


class SetpointShaper:
    """Per-drone shaped setpoints, velocities and accelerations (N drones, leader first; horizontal)."""

    def __init__(self, num_drones: int, config: ShapingConfig, dt_s: float) -> None:
        self.config, self.dt_s, self.num_drones = config, float(dt_s), int(num_drones)
        self.position_m = np.zeros((num_drones, 2))
        self.velocity_m_s = np.zeros((num_drones, 2))
        self.accel_m_s2 = np.zeros((num_drones, 2))
        self._prev_target_m = np.zeros((num_drones, 2))
        self._target_velocity_m_s = np.zeros((num_drones, 2))
        self._started = False

    def reset(self, pos_m: np.ndarray) -> None:
        """Start at rest at the (N, 2+) measured positions."""
        xy = np.asarray(pos_m, float)[:, :2]
        self.position_m = xy.copy()
        self._prev_target_m = xy.copy()
        self._target_velocity_m_s[:] = 0.0
        self.velocity_m_s[:] = 0.0
        self.accel_m_s2[:] = 0.0
        self._started = True

    def shape(
        self,
        drones: slice,
        target_xy_m: np.ndarray,
        view: StepView,
        follow_target_velocity: bool = False,
        carrier_velocity_m_s: np.ndarray | None = None,
    ) -> np.ndarray:
        """(S, 2) shaped setpoints of ``drones`` for their (S, 2) targets (the targets when disabled).

        ``follow_target_velocity``: add the targets' own velocity (finite difference, its change capped at
        ``max_accel_m_s2 dt`` a step) to the wanted velocity and brake relative to it: no lag behind a smooth
        target, an overshoot of ``u^2 / (2 a_max)`` where it stops at once (for the leader, whose command is
        acceleration-limited already; a chattering target would be amplified).
        ``carrier_velocity_m_s``: (S, 2) or (2,) velocity the targets are carried at instead (the followers:
        the leader's shaped velocity, which changes by at most ``max_accel_m_s2 dt`` a step); the targets'
        own jumps on top of it are shaped as without it.
        """
        target = np.asarray(target_xy_m, float).reshape(-1, 2)
        cfg, dt = self.config, self.dt_s
        if not cfg.enabled:
            self.position_m[drones] = target
            return target.copy()
        if not self._started:
            self.reset(view.pos_m)
        p, v = self.position_m[drones], self.velocity_m_s[drones]
        raw = _clip_norm((target - self._prev_target_m[drones]) / dt, cfg.max_speed_m_s)
        ff = self._target_velocity_m_s[drones] + _clip_norm(
            raw - self._target_velocity_m_s[drones], cfg.max_accel_m_s2 * dt
        )
        if carrier_velocity_m_s is not None:
            ff = np.broadcast_to(np.asarray(carrier_velocity_m_s, float).reshape(-1, 2), ff.shape).copy()
        elif not follow_target_velocity:
            ff[:] = 0.0
        self._target_velocity_m_s[drones] = ff
        self._prev_target_m[drones] = target
        error = target - p - ff * dt  # where the target is from where this step, at its velocity, takes p
        dist = np.linalg.norm(error, axis=1, keepdims=True)
        unit = error / np.maximum(dist, 1e-12)
        left = np.maximum(
            dist - np.maximum(((v - ff) * unit).sum(axis=1, keepdims=True), 0.0) * dt / 2.0, 0.0
        )
        h = cfg.max_accel_m_s2 * dt / 2.0
        closing = np.minimum(np.sqrt(h * h + 2.0 * cfg.max_accel_m_s2 * left) - h, left / dt)
        wanted = _clip_norm(ff + unit * closing, cfg.max_speed_m_s)
        a = _clip_norm((wanted - v) / dt, cfg.max_accel_m_s2)
        new_p = p + v * dt + 0.5 * a * dt * dt
        new_v = v + a * dt
        if cfg.clearance_m > 0.0 and view.centres_m.shape[0]:
            new_p, new_v = self._keep_clear(p, new_p, new_v, target, view)
            a = _clip_norm((new_v - v) / dt, cfg.max_accel_m_s2)  # the feed-forward stays within the bound
        self.position_m[drones], self.velocity_m_s[drones], self.accel_m_s2[drones] = new_p, new_v, a
        return new_p.copy()

    def _keep_clear(
        self, p: np.ndarray, new_p: np.ndarray, new_v: np.ndarray, target: np.ndarray, view: StepView
    ) -> tuple[np.ndarray, np.ndarray]:
        """``new_p`` pushed out to ``min(clearance, target's distance)`` from each obstacle it cut into, the
        step from ``p`` capped at the step bound; ``new_v`` without its component into those obstacles."""
        dist, normal = view.query(np.vstack([new_p, target]))
        s = new_p.shape[0]
        keep = np.minimum(self.config.clearance_m, dist[s:])  # (S, O)
        short = np.maximum(keep - dist[:s], 0.0)  # (S, O)
        if not short.any():
            return new_p, new_v
        pushed = new_p + np.einsum("so,soc->sc", short, normal[:s])
        step = _clip_norm(pushed - p, self.config.max_step_m(self.dt_s))
        into = short > 0.0
        v = new_v.copy()
        for j, o in zip(*np.nonzero(into), strict=True):
            v[j] -= min(0.0, float(v[j] @ normal[j, o])) * normal[j, o]
        return p + step, v


class ShapeLeaderSetpoint:
    """The leader's setpoint after shaping (the last stage of the leader's chain)."""

    def __init__(self, shaper: SetpointShaper) -> None:
        self.shaper = shaper

    def apply(self, view: StepView, command: LeaderStep) -> LeaderStep:
        shaped = self.shaper.shape(slice(0, 1), command.setpoint_xy_m, view, follow_target_velocity=True)
        return replace(command, setpoint_xy_m=shaped[0])


class ShapeFollowerSetpoints:
    """The followers' setpoints after shaping (the last stage of the followers' chain)."""

    def __init__(self, shaper: SetpointShaper) -> None:
        self.shaper = shaper

    def apply(self, view: StepView, command: FollowerStep) -> FollowerStep:
        """The targets shaped, carried at the leader's shaped velocity (at rest while yielding)."""
        if command.xy_m is None or command.xy_m.shape[0] == 0:
            return command
        carrier = np.where(command.yielding[:, None], 0.0, self.shaper.velocity_m_s[0][None, :])
        shaped = self.shaper.shape(slice(1, None), command.xy_m, view, carrier_velocity_m_s=carrier)
        return replace(command, xy_m=shaped)


def feed_forward_3d(xy: np.ndarray) -> np.ndarray:
    """(N, 3) from (N, 2) horizontal vectors (zero vertical component: the altitude is constant)."""
    return np.hstack([xy, np.zeros((xy.shape[0], 1))])
