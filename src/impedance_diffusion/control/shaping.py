"""Setpoint shaping: the last stage of every drone's chain turns its target into a setpoint a drone can fly.

Each drone's shaped point ``p`` (where the drone is to be) moves with a velocity ``v`` and an acceleration
``a`` bounded by :class:`ShapingConfig`: ``|v| <= max_speed_m_s``, ``|a| <= max_accel_m_s2``. One step of
period ``dt`` (per drone, horizontally; the altitude is the controller's constant):

1. the error ``e`` to the target and the distance left once this step's travel at the current velocity is
   counted, ``d = |e| - max((v - u) . e_hat, 0) dt / 2``;
2. the wanted velocity ``u + e_hat * min(sqrt(h^2 + 2 a_max d) - h, d / dt)``, ``h = a_max dt / 2``: the
   fastest from which the point still stops at the target at ``max_accel_m_s2``, and no faster than arriving
   in one step; capped at ``max_speed_m_s``.
   ``u`` is the velocity the target is carried at (``v - u`` is braked): for the leader its velocity
   command, for a follower the leader's shaped velocity (its slot moves with the leader), zero for a
   follower that takes a goal slot or escapes along a grid path; so no drone trails a smoothly moving
   target by the braking distance;
3. ``a``: the change to it in one step, capped at ``max_accel_m_s2``; ``v' = v + a dt`` (a convex combination of
   two velocities within the cap, so within it too) and ``p' = p + v dt + a dt^2 / 2``.

The setpoint sent is ``p`` plus a lead, ``lead`` the leader's lag feed-forward (the drone's ``tracking_lag_s``
times the feed-forward's share, :meth:`~impedance_diffusion.control.apf.LeaderCommand.feedforward_lead_s`):

- the leader's setpoint is ``p + lead v``, the acceleration scaled down where ``|v + lead a|`` would pass
  ``max_speed_m_s``. Its target is the command's reference (where the drone is to be) and the shaped point
  is written back as the reference, so the reference integrates the velocity command from the shaped point
  and the drone flies it at the command's speed. (A target built from the command's setpoint less ``lead``
  times the shaped velocity closes a loop of gain ``lead / dt`` (10.8 at 24 Hz) through the shaper's own
  velocity: it chattered at the step bound, 0.8-1.1 m/s in an open cruise.) The setpoint is held within the
  command's reference lead of the measured drone (the unshaped command's own clamp), so the drone is never
  pulled faster than the command's speed. While yielding the setpoint goes straight at the yield's setpoint,
  by the step bound each step (:meth:`SetpointShaper.step_towards`): shaped like a target, it stayed
  0.3-0.5 m ahead of the drone while the yield's setpoint lay behind it, and the leader touched walkers at
  1.0-1.4 m/s. The first shaped step after a yield starts from the leader's measured velocity: the straight
  steps' own rate (up to ``max_speed_m_s`` where the setpoint was pulled back) is no velocity the drone flies,
  and taken as the shaped point's it put the leader's reference ``lead`` times it (up to 0.8 m) ahead of the
  setpoint (in one walker-sweep run 0.74 m in one step, to 0.33 m from a walker, where the APF's repulsion
  turned the leader back: 14.0 s to the goal where the unshaped flight took 5.9 s);
- a follower's target is its slot around the leader's setpoint, which moves with ``v_L + lead a_L``: its
  shaped point is carried at the leader's shaped velocity ``v_L`` towards the slot less ``lead v_L`` (the slot
  around the leader's shaped point) and its setpoint is ``p + lead v_L``. A follower on its slot then moves
  with the leader's setpoint exactly, also while the leader speeds up or slows down (a setpoint shaped
  towards the slot itself trailed it by ``lead a_L``: open-flight formation RMS 0.075 m against 0.0001 m
  unshaped); the follower's own corrections are not led, so the drone's lag still smooths a target that
  jumps. A follower on a goal slot or escaping has no lead. A yielding follower's setpoint goes straight at
  the yield's setpoint by the step bound, as the leader's does (shaped like a target, its point trailed the
  yield's by about ``u^2 / (2 a_max)`` and the drone flew about three quarters of the yield's speed: in the
  walker sweep, followers met the walkers they yielded to).

Every step is finally capped at ``max_speed_m_s dt + max_accel_m_s2 dt^2 / 2`` (:meth:`ShapingConfig.
max_step_m`), so two consecutive setpoints of a drone never differ by more.

Shaping lags a target that jumps, and a lagging setpoint may break what the chain's projections kept the
target out of. Two re-checks follow: a setpoint that cut into an obstacle's clearance band is put back at
least ``min(clearance, the target's own distance)`` from every obstacle surface (along the obstacle's
normal; the clearance is ``clearance_m``, or an obstacle's own where the controller gives a larger one: a
person's protective separation, which the targets keep and a lagging setpoint cut into; a walker's only where
it walks towards the setpoint, its yields keep it otherwise), and the followers' setpoints kept from the
leader's and from each other's as far as their targets are (:meth:`SetpointShaper.keep_apart`: the targets'
own separation constraints, never within ``min_drone_gap_m``); each with the step capped at the same bound,
the velocity's component into the constraint dropped. The state is per drone and reset with the controller,
from the measured positions at rest. Disabled (the default, see :class:`ShapingConfig`), the targets are sent
as they are.

The setpoints go out as position setpoints: they already lead each drone by its tracking lag, and a velocity
feed-forward on top counts the lag twice (a drone that tracks a full-state setpoint closely then flies
``lead v`` ahead of where the controller expects it). ``ShapingConfig(feed_forward=True)`` sends the shaped
velocity and acceleration too (cflib's full-state setpoints), for a drone model with no lag to make up.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from impedance_diffusion.control.apf import LeaderCommand
from impedance_diffusion.control.followers.stages import FollowerStep
from impedance_diffusion.control.leader.stages import LeaderStep
from impedance_diffusion.control.view import StepView
from impedance_diffusion.validation import check_bool, check_fields, check_non_negative, check_positive


@dataclass(frozen=True)
class ShapingConfig:
    """Limits of the shaped setpoints.

    Attributes:
        enabled: shape the setpoints (False, the default: the chains' targets are sent as they are). Off by
            default still in the embedded simulator: shaped, every step is within the bound and the paper
            sets fly 100 / 100 without contact, but the walker sweep arrives in 83 of 100 runs (95 unshaped)
            with a contact run at 1.4 m/s, and 43 of its runs keep 0.30 m from every person (58 unshaped;
            ``docs/benchmarks.md``, "Out of a yield, the shaped leader from its own velocity").
        feed_forward: send the shaped velocity and acceleration with the setpoints (full-state setpoints;
            False, the default: position setpoints, which lead each drone by its tracking lag already).
        max_speed_m_s: speed bound of a setpoint, m/s (2.0; a Crazyflie flies it with margin).
        max_accel_m_s2: acceleration bound of a setpoint, m/s^2 (4.5, the leader's command limit).
        clearance_m: surface distance from every obstacle a shaped setpoint is kept at (when its target is at
            least that far), m (0.15, the followers' target clearance; an obstacle's own clearance where the
            controller gives a larger one, see :class:`SetpointShaper`; 0 turns the check off).
        min_drone_gap_m: no two shaped setpoints are closer than this, m (0.15: drones of 0.05 m radius
            touch at 0.10 m between centres).
    """

    enabled: bool = False
    feed_forward: bool = False
    max_speed_m_s: float = 2.0
    max_accel_m_s2: float = 4.5
    clearance_m: float = 0.15
    min_drone_gap_m: float = 0.15

    def __post_init__(self) -> None:
        check_fields(self, check_bool, ("enabled", "feed_forward"))
        check_fields(self, check_positive, ("max_speed_m_s", "max_accel_m_s2"))
        check_fields(self, check_non_negative, ("clearance_m", "min_drone_gap_m"))

    def max_step_m(self, dt_s: float) -> float:
        """Largest distance between two consecutive shaped setpoints at period ``dt_s``: v dt + a dt^2 / 2."""
        return self.max_speed_m_s * dt_s + 0.5 * self.max_accel_m_s2 * dt_s * dt_s


#: A follower within :data:`HELD_NEAR_WALKER_M` of a walker whose target the safety projections (separation,
#: obstacle clearance, a yield's speed limits) moved farther than this is held there, not carried with the
#: leader: its setpoint is shaped towards the target without the leader's velocity and lead (m). Carried, its
#: setpoint ran ``lead v_L`` past the held target, towards the person the projection held it from (a
#: walker-sweep contact, E8_A at 0.7 m/s). Away from walkers the projections' nudges stay carried (held
#: there too, E1_A's follower ended 0.8 m off its slot outside the deflection radii).
HELD_TARGET_M = 0.10
#: Surface distance from a walker within which a held target is not carried (m).
HELD_NEAR_WALKER_M = 1.0


def _clip_norm(vectors: np.ndarray, limit: float) -> np.ndarray:
    """(S, 2) rows scaled down to norm ``limit`` where longer."""
    norm = np.linalg.norm(vectors, axis=1, keepdims=True)
    return vectors * np.minimum(1.0, limit / np.maximum(norm, 1e-12))


class SetpointShaper:
    """Per-drone shaped setpoints (``position_m``), shaped points (``point_m``: where each drone is to be, the
    setpoint less its lead), their velocities and accelerations (N drones, leader first; horizontal)."""

    def __init__(
        self,
        num_drones: int,
        config: ShapingConfig,
        dt_s: float,
        obstacle_clearance_m: np.ndarray | None = None,
    ) -> None:
        """``obstacle_clearance_m``: (O,) each obstacle's own setpoint clearance, m, where larger than
        ``config.clearance_m`` (the controller's obstacles, in its order; None: ``config.clearance_m`` for
        every one)."""
        self.config, self.dt_s, self.num_drones = config, float(dt_s), int(num_drones)
        self._own_clearance_m = (
            None if obstacle_clearance_m is None else np.asarray(obstacle_clearance_m, float).reshape(-1)
        )
        self.position_m = np.zeros((num_drones, 2))
        self.point_m = np.zeros((num_drones, 2))
        self._before_m = np.zeros((num_drones, 2))  # the setpoints of the step before
        self.velocity_m_s = np.zeros((num_drones, 2))
        self.accel_m_s2 = np.zeros((num_drones, 2))
        self._led_m = np.zeros((num_drones, 2))  # each setpoint's lead over its shaped point
        self._prev_target_m = np.zeros((num_drones, 2))
        self._target_velocity_m_s = np.zeros((num_drones, 2))
        self._stepped = np.zeros(num_drones, bool)  # the last step was a yield's straight step
        self._started = False

    def reset(self, pos_m: np.ndarray) -> None:
        """Start at rest at the (N, 2+) measured positions."""
        xy = np.asarray(pos_m, float)[:, :2]
        self.position_m = xy.copy()
        self.point_m = xy.copy()
        self._before_m = xy.copy()
        self._prev_target_m = xy.copy()
        self._target_velocity_m_s[:] = 0.0
        self.velocity_m_s[:] = 0.0
        self.accel_m_s2[:] = 0.0
        self._led_m[:] = 0.0
        self._stepped[:] = False
        self._started = True

    def shape(
        self,
        drones: slice | np.ndarray,
        target_xy_m: np.ndarray,
        view: StepView,
        follow_target_velocity: bool = False,
        carrier_velocity_m_s: np.ndarray | None = None,
        lead_s: float = 0.0,
        setpoint_target_xy_m: np.ndarray | None = None,
        lead_carrier: bool = False,
        max_lead_m: float | None = None,
    ) -> np.ndarray:
        """(S, 2) shaped setpoints of ``drones`` (a slice or indices) for their (S, 2) targets (the targets when
        disabled).

        ``follow_target_velocity``: add the targets' own velocity (finite difference, its change capped at
        ``max_accel_m_s2 dt`` a step) to the wanted velocity and brake relative to it: no lag behind a smooth
        target, an overshoot of ``u^2 / (2 a_max)`` where it stops at once (a chattering target would be
        amplified).
        ``carrier_velocity_m_s``: (S, 2) or (2,) velocity the targets are carried at instead (the leader: its
        velocity command; the followers: the leader's shaped velocity); the targets' own jumps on top of it
        are shaped as without it.
        ``lead_s``: the setpoint returned leads the shaped point by ``lead_s`` times its velocity (the targets
        are then where the drones are to be, see the module's docstring), or times the carrier velocity with
        ``lead_carrier``.
        ``setpoint_target_xy_m``: (S, 2) the targets as setpoints (the obstacle re-check keeps a setpoint as
        far out as these; default ``target_xy_m``).
        ``max_lead_m``: the setpoints are held within this distance of the measured drones (the shaped points
        are then pulled back with them).
        """
        target = np.asarray(target_xy_m, float).reshape(-1, 2)
        cfg, dt = self.config, self.dt_s
        if not cfg.enabled:
            self.position_m[drones] = target
            return target.copy()
        if not self._started:
            self.reset(view.pos_m)
        sp, p, v = self.position_m[drones], self.point_m[drones], self.velocity_m_s[drones]
        stepped = self._stepped[drones].copy()
        self._stepped[drones] = False
        if lead_s > 0.0 and not lead_carrier and stepped.any():
            # out of a yield and led by the point's velocity: from the drone's own, not the straight steps' rate
            v = np.where(stepped[:, None], _clip_norm(view.vel_m_s[drones, :2], cfg.max_speed_m_s), v)
        self._before_m[drones] = sp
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
        lead = float(lead_s)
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
        if lead > 0.0 and not lead_carrier:
            a = a * _lead_scale(v, lead * a, cfg.max_speed_m_s)
        new_p = p + v * dt + 0.5 * a * dt * dt
        new_v = v + a * dt
        led = lead * (ff if lead_carrier else new_v)
        wanted_sp = new_p + led
        if max_lead_m is not None:  # no farther ahead of the drone than its command's reference lead
            here = view.pos_m[drones, :2]
            wanted_sp = here + _clip_norm(wanted_sp - here, max_lead_m)
        new_sp = sp + _clip_norm(wanted_sp - sp, cfg.max_step_m(dt))
        if cfg.clearance_m > 0.0 and view.centres_m.shape[0]:
            wanted = target if setpoint_target_xy_m is None else np.asarray(setpoint_target_xy_m, float)
            new_sp, new_v = self._keep_clear(sp, new_sp, new_v, wanted.reshape(-1, 2), view)
            a = _clip_norm((new_v - v) / dt, cfg.max_accel_m_s2)  # the feed-forward stays within the bound
        if not lead_carrier:
            led = lead * new_v
        new_p = new_sp - led
        self._led_m[drones] = led
        self.position_m[drones], self.velocity_m_s[drones], self.accel_m_s2[drones] = new_sp, new_v, a
        self.point_m[drones] = new_p
        return new_sp.copy()

    def step_towards(self, drones: slice | np.ndarray, target_xy_m: np.ndarray, view: StepView) -> np.ndarray:
        """(S, 2) setpoints moved straight towards the (S, 2) targets by at most the step bound (a yield's
        setpoint: reached as fast as a drone may be sent); the shaped points are the setpoints, at the
        velocity of that step (its speed within ``max_speed_m_s``; the acceleration bound is not kept, the
        acceleration reported is capped at it). The next :meth:`shape` of a drone led by its shaped point's
        velocity (the leader) starts from its measured velocity."""
        target = np.asarray(target_xy_m, float).reshape(-1, 2)
        if not self.config.enabled:
            self.position_m[drones] = target
            return target.copy()
        if not self._started:
            self.reset(view.pos_m)
        sp, dt = self.position_m[drones], self.dt_s
        new_sp = sp + _clip_norm(target - sp, self.config.max_step_m(dt))
        v = _clip_norm((new_sp - sp) / dt, self.config.max_speed_m_s)
        self.accel_m_s2[drones] = _clip_norm((v - self.velocity_m_s[drones]) / dt, self.config.max_accel_m_s2)
        self._before_m[drones] = sp
        self.position_m[drones] = self.point_m[drones] = new_sp
        self.velocity_m_s[drones], self._led_m[drones] = v, 0.0
        self._prev_target_m[drones] = target
        self._stepped[drones] = True
        return new_sp.copy()

    def keep_apart(
        self,
        drones: slice,
        min_separation_m: float,
        view: StepView,
        targets_xy_m: np.ndarray,
        pair_separation_m: np.ndarray | None = None,
    ) -> np.ndarray:
        """(S, 2) the shaped setpoints of followers ``drones`` kept from the leader's and from each other's.

        The targets' own separation constraints
        (:func:`~impedance_diffusion.control.formation.enforce_separation`), which lagging shaped setpoints may
        break, are checked again on the setpoints:

        - the leader: along the line from the leader to each follower now, a setpoint short of
          ``min_separation_m`` beyond the leader's is moved along its way to its (S, 2) target until it is
          that far, or onto the target where the target itself is not (the projections' obstacle clearance
          overrode its separation), never further along that line: pushed along it, a lagging setpoint was
          pushed into the person its target kept clear of (E7_B at 1.0 m/s; P2's E8_A, 0.001 m);
        - two followers: along the line joining them now, their setpoints keep the drones' order at least
          their (S, S) ``pair_separation_m`` (default ``min_separation_m``) apart, or as far as their targets
          do where less, a shortfall split evenly;
        - no two setpoints closer than :attr:`ShapingConfig.min_drone_gap_m`.

        The step from the last setpoint stays within the bound; the velocity loses its component against the
        push.
        """
        sp = self.position_m[drones]
        if not self.config.enabled or min_separation_m <= 0.0 or sp.shape[0] == 0:
            return sp.copy()
        targets = np.asarray(targets_xy_m, float).reshape(-1, 2)
        floor = self.config.min_drone_gap_m
        lead, x, x_lead = self.position_m[0], view.pos_m[drones, :2], view.pos_m[0, :2]
        normal = _unit_rows(x - x_lead)
        need = float(min_separation_m)
        own_lead = ((targets - lead) * normal).sum(axis=1)
        n_pair = _unit_rows(x[:, None, :] - x[None, :, :])  # (S, S, 2) from drone j towards drone i
        sep = np.full(n_pair.shape[:2], float(min_separation_m))
        if pair_separation_m is not None:
            sep = np.minimum(sep, np.asarray(pair_separation_m, float))
        own = ((targets[:, None, :] - targets[None, :, :]) * n_pair).sum(axis=2)
        need_pair = np.where(np.eye(sp.shape[0], dtype=bool), -np.inf, np.minimum(sep, own))
        wanted = sp.copy()
        for _ in range(2):
            wanted += _towards(((wanted - lead) * normal).sum(axis=1), own_lead, need)[:, None] * (targets - wanted)
            wanted = _outside(wanted, lead[None, :], floor)
            rel = ((wanted[:, None, :] - wanted[None, :, :]) * n_pair).sum(axis=2)
            short = np.maximum(need_pair - rel, 0.0)  # (S, S), symmetric: each drone takes half
            wanted += 0.5 * (short[:, :, None] * n_pair).sum(axis=1)
            for j in range(1, sp.shape[0]):
                wanted[j:] = _outside(wanted[j:], wanted[j - 1 : j], floor)
        moved = np.linalg.norm(wanted - sp, axis=1) > 1e-12
        if not moved.any():
            return sp.copy()
        prev = self._before_m[drones]
        pushed = prev + _clip_norm(wanted - prev, self.config.max_step_m(self.dt_s))
        push = _unit_rows(wanted - sp)
        v = self.velocity_m_s[drones]
        v -= np.minimum((v * push).sum(axis=1), 0.0)[:, None] * push * moved[:, None]
        self.position_m[drones] = pushed
        self.point_m[drones] = pushed - self._led_m[drones]
        self.velocity_m_s[drones] = v
        return pushed.copy()

    def _keep_clear(
        self, p: np.ndarray, new_p: np.ndarray, new_v: np.ndarray, target: np.ndarray, view: StepView
    ) -> tuple[np.ndarray, np.ndarray]:
        """``new_p`` pushed out to ``min(clearance, target's distance)`` from each obstacle it cut into, the
        step from ``p`` capped at the step bound; ``new_v`` without its component into those obstacles."""
        dist, normal = view.query(np.vstack([new_p, target]))
        s = new_p.shape[0]
        clearance = self.config.clearance_m
        own = self._own_clearance_m
        if own is not None and own.shape[0] == dist.shape[1]:  # a walker's: where it walks towards the point
            rel = new_p[:, None, :] - view.centres_m[None, :, :]
            closing = (rel * view.obstacle_velocity_m_s[None, :, :]).sum(axis=2) > 0.0  # (S, O)
            clearance = np.where(view.walking[None, :] & ~closing, clearance, np.maximum(clearance, own)[None, :])
        keep = np.minimum(clearance, dist[s:])  # (S, O)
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


def _unit_rows(vectors: np.ndarray) -> np.ndarray:
    """(..., 2) vectors scaled to unit length (zero vectors stay zero)."""
    norm = np.linalg.norm(vectors, axis=-1, keepdims=True)
    return np.where(norm > 1e-9, vectors / np.maximum(norm, 1e-9), 0.0)


def _towards(now_m: np.ndarray, target_m: np.ndarray, need_m: float) -> np.ndarray:
    """(S,) share of the way to the targets that brings (S,) separations ``now_m`` up to ``need_m``, the
    targets' own being ``target_m``: 0 where met already or where the target has less, 1 where even the
    target falls short (it is where the chain's projections put it)."""
    short = need_m - now_m
    gain = target_m - now_m
    share = np.where(gain > 1e-9, short / np.maximum(gain, 1e-9), 0.0)
    return np.where(short > 0.0, np.clip(share, 0.0, 1.0), 0.0)


def _outside(points_m: np.ndarray, centre_m: np.ndarray, radius_m: float) -> np.ndarray:
    """(S, 2) points moved radially out to ``radius_m`` from the (1, 2) ``centre_m`` where closer (a point on
    the centre stays)."""
    rel = points_m - centre_m
    dist = np.linalg.norm(rel, axis=1, keepdims=True)
    return np.where((dist < radius_m) & (dist > 1e-9), centre_m + _unit_rows(rel) * radius_m, points_m)


def _lead_scale(v: np.ndarray, lead_accel: np.ndarray, limit: float) -> np.ndarray:
    """(S, 1) largest ``s`` in [0, 1] with ``|v + s lead_accel| <= limit`` (rows of ``v`` within it)."""
    a2 = (lead_accel * lead_accel).sum(axis=1, keepdims=True)
    b = (v * lead_accel).sum(axis=1, keepdims=True)
    c = np.minimum((v * v).sum(axis=1, keepdims=True) - limit * limit, 0.0)
    root = (-b + np.sqrt(b * b - a2 * c)) / np.maximum(a2, 1e-12)
    return np.clip(np.where(a2 > 1e-12, root, 1.0), 0.0, 1.0)


class ShapeLeaderSetpoint:
    """The leader's setpoint after shaping (the last stage of the leader's chain)."""

    def __init__(self, shaper: SetpointShaper, leader: LeaderCommand) -> None:
        self.shaper, self.leader = shaper, leader

    def apply(self, view: StepView, command: LeaderStep) -> LeaderStep:
        if not self.shaper.config.enabled:
            return command
        lead, leader = self.leader.feedforward_lead_s(), self.leader
        if command.yielding:
            shaped = self.shaper.step_towards(slice(0, 1), command.setpoint_xy_m, view)
            leader.reference_m = shaped[0].copy()
            return replace(command, setpoint_xy_m=shaped[0])
        max_lead = leader.config.max_reference_lead_m
        if command.max_speed_m_s is not None:
            max_lead = min(max_lead, command.max_speed_m_s * leader.drone.tracking_lag_s)
        shaped = self.shaper.shape(
            slice(0, 1),
            leader.reference_m,
            view,
            carrier_velocity_m_s=leader.velocity_m_s,
            lead_s=lead,
            max_lead_m=max_lead,
        )
        leader.reference_m = self.shaper.point_m[0].copy()  # the reference is where the drone is to be
        return replace(command, setpoint_xy_m=shaped[0])


class ShapeFollowerSetpoints:
    """The followers' setpoints after shaping (the last stage of the followers' chain)."""

    def __init__(
        self, shaper: SetpointShaper, min_separation_m: float = 0.0, leader: LeaderCommand | None = None
    ) -> None:
        self.shaper, self.min_separation_m, self.leader = shaper, float(min_separation_m), leader

    def apply(self, view: StepView, command: FollowerStep) -> FollowerStep:
        """The targets shaped, carried at the leader's shaped velocity and led by ``lead`` times it as the
        leader's setpoint is (at rest and without a lead on a goal slot or escaping; a yield's setpoint at
        the step bound), then kept from the leader's and each other's setpoints."""
        if command.xy_m is None or command.xy_m.shape[0] == 0:
            return command
        yielding = np.asarray(command.yielding, bool)
        still = yielding if command.off_formation is None else yielding | command.off_formation
        if command.wanted_xy_m is not None and view.walking.any():  # held from a walker: not carried
            held = np.linalg.norm(command.xy_m - command.wanted_xy_m, axis=1) > HELD_TARGET_M
            near = (view.followers_dist_m[:, view.walking] < HELD_NEAR_WALKER_M).any(axis=1)
            still = still | (held & near)
        lead = self.leader.feedforward_lead_s() if self.leader is not None else 0.0
        carrier = np.where(still[:, None], 0.0, self.shaper.velocity_m_s[0][None, :])
        free, yields = np.flatnonzero(~yielding), np.flatnonzero(yielding)
        if free.size:
            self.shaper.shape(
                free + 1,
                command.xy_m[free] - lead * carrier[free],  # where each drone is to be: its slot
                view,
                carrier_velocity_m_s=carrier[free],
                lead_s=lead,
                setpoint_target_xy_m=command.xy_m[free],
                lead_carrier=True,
            )
        if yields.size:  # a yield's setpoint is reached as fast as a drone may be sent, as the leader's
            self.shaper.step_towards(yields + 1, command.xy_m[yields], view)
        setpoints = self.shaper.keep_apart(
            slice(1, None), self.min_separation_m, view, command.xy_m, command.pair_separation_m
        )
        return replace(command, xy_m=setpoints)


def feed_forward_3d(xy: np.ndarray) -> np.ndarray:
    """(N, 3) from (N, 2) horizontal vectors (zero vertical component: the altitude is constant)."""
    return np.hstack([xy, np.zeros((xy.shape[0], 1))])
