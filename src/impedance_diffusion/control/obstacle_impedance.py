"""Drone--obstacle interaction impedance (the paper's "Drone-Obstacle Interaction Impedance").

For a follower target ``x_j`` within the deflection radius ``d_def`` of an obstacle (distance ``d`` to the
nearest footprint point, see :mod:`~impedance_diffusion.world.obstacle_field`):

* penetration ``delta = d_def - d``;
* ``delta'`` and ``delta''`` by backward finite differences over control steps, kept per follower--obstacle
  pair and cleared when the pair leaves the region. A difference needs its history, so a pair's first step
  inside uses ``delta' = delta'' = 0`` and its second ``delta'' = 0`` (no spike from a missing history);
* force ``F_n = k delta + d delta' + m delta''`` with the obstacle class's ``(m, k, d)``;
* displacement ``u = 0.5 F_n / m * h^2 * n_hat`` along the away-from-obstacle normal, added to the target.

``h`` is the control period ``dt`` by default: the paper's equation, faithfully. At 24 Hz that is a push of a
few millimetres (e.g. human, delta = 0.5 m: 7 mm). ``horizon_s`` replaces ``h``: ``u`` is then the distance
the virtual mass travels from rest under ``F_n`` in ``horizon_s`` (a gain of ``(horizon_s / dt)^2``).

``cap_at_penetration`` (beyond the paper; on in the swarm controller's default config) limits each pair's
``|u|`` to its penetration ``delta``: a target is never pushed past the edge of the deflection region. At rest
``|u| = 0.5 k h^2 / m delta`` is well under ``delta`` for Table I, so the cap only cuts the spikes of the
``delta''`` difference when the target jumps (a leader yielding to a walker moves its setpoint by centimetres
in one step, which the second difference turns into metres).

``UNILATERAL`` (True) clips ``F_n`` at 0: a virtual contact can push a follower away but never pull it
towards the obstacle, which the damping term would otherwise do while the follower leaves the region. The
paper is silent on the sign. Regions of several obstacles may overlap; their displacements add.

``d`` and ``n_hat`` are evaluated at the follower's formation target ``x_j`` (the paper's ``x_j^new = x_j +
u``, and the authors' code). Targets follow the leader's setpoint, which carries no pose noise, so the finite
differences are clean and the correction is a pure feed-forward with no loop through the drone (evaluated at
the measured follower, ``delta''`` closes a loop through the drone and oscillates at the control rate; measured
and not kept, see ``docs/benchmarks.md``). With ``at_flown_slot`` they are evaluated, for the obstacles standing
still, at the target less the leader's velocity command times the drones' tracking lag: the point where the
follower's drone flies the target, as the targets ride on the leader's lag-led setpoint. That point carries no
pose noise either, and the push starts and ends where the drone enters and leaves the deflection radius, not a
tracking lag ahead of it; with ``lead_return`` a push that shrinks is sent one tracking lag ahead of its decay,
so the drone is back on its slot as it leaves the radius. Both are off by default (see
:class:`~impedance_diffusion.control.followers.stages.ObstacleDeflection` and ``docs/benchmarks.md``).

:func:`keep_clear` is the safety complement (a static projection, no derivatives, so no such loop): whatever
the impedance does, a follower's final target must lie on the follower's side of the tangent line to each
obstacle at the obstacle point nearest to the follower, at least ``Clearances.obstacle_m`` from it. For a convex
footprint the straight way from the drone to its target then never crosses the obstacle, even when the
undeflected target passes through a small obstacle's centre.

A target behind an obstacle (the obstacle blocks the way, not the destination) projects onto the follower's
own tangent line: the follower would come to rest at the obstacle, a local minimum of the potential. With
``slide`` (see :func:`keep_clear`), such a target is also moved along the tangent line, towards the side where
the target lies, by the depth the projection removed (at most ``slide_cap_m``): the follower slides around the
obstacle until its way to the slot is free.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from impedance_diffusion.validation import (
    check_bool,
    check_fields,
    check_non_negative,
    check_positive,
)

#: Clip ``F_n`` at 0 (push only; see the module docstring).
UNILATERAL = True


@dataclass(frozen=True)
class ObstacleImpedanceConfig:
    """Settings of the drone--obstacle impedance (the targets' clearance is ``Clearances.obstacle_m``).

    Attributes:
        horizon_s: ``h`` in ``u = 0.5 F_n / m h^2``, s; None (the default) means the control period (the
            paper).
        escape_slide_m: a target blocked by an obstacle it is clear of is moved along the follower's tangent
            line by at most this much per step, so the follower goes around the obstacle instead of stalling
            at it (:func:`keep_clear`'s ``slide_cap_m``); the same cap slides a follower blocked by the leader
            around it (:func:`~impedance_diffusion.control.formation.enforce_separation`'s ``slide_cap_m``),
            m (0 = off); default 0.30.
        cap_at_penetration: limit each pair's displacement to its penetration ``delta`` (see the module
            docstring); default False (the paper).
        at_flown_slot: evaluate ``d`` and ``n_hat`` of the obstacles standing still where the follower's drone
            flies its target, the target less the leader's velocity command times the drones' tracking lag,
            instead of at the target itself (walkers' stay at the target;
            :class:`~impedance_diffusion.control.followers.stages.ObstacleDeflection`); default False (the
            paper's ``x_j``).
        lead_return: a push that shrinks is sent one tracking lag ahead of its decay (the same class); default
            False.
    """

    horizon_s: float | None = None
    escape_slide_m: float = 0.30
    cap_at_penetration: bool = False
    at_flown_slot: bool = False
    lead_return: bool = False

    def __post_init__(self) -> None:
        if self.horizon_s is not None:
            check_fields(self, check_positive, ("horizon_s",))
        check_bool("ObstacleImpedanceConfig", "cap_at_penetration", self.cap_at_penetration)
        check_bool("ObstacleImpedanceConfig", "at_flown_slot", self.at_flown_slot)
        check_bool("ObstacleImpedanceConfig", "lead_return", self.lead_return)
        check_fields(self, check_non_negative, ("escape_slide_m",))


def impedance_force_n(
    delta_m: np.ndarray,
    delta_dot_m_s: np.ndarray,
    delta_ddot_m_s2: np.ndarray,
    mass_kg: np.ndarray,
    stiffness_n_per_m: np.ndarray,
    damping_ns_per_m: np.ndarray,
    unilateral: bool = True,
) -> np.ndarray:
    """``F_n = k delta + d delta' + m delta''`` elementwise (broadcasting); clipped at 0 when unilateral."""
    f = stiffness_n_per_m * delta_m + damping_ns_per_m * delta_dot_m_s + mass_kg * delta_ddot_m_s2
    return np.maximum(f, 0.0) if unilateral else f


def deflection_m(force_n: np.ndarray, mass_kg: np.ndarray, horizon_s: float) -> np.ndarray:
    """Magnitude ``0.5 F_n / m * h^2`` of the displacement in metres (elementwise)."""
    return 0.5 * force_n / mass_kg * horizon_s**2


class PairDifferences:
    """Backward finite differences of ``delta`` per (follower, obstacle) pair, reset outside the region.

    Args:
        num_followers: F.
        num_obstacles: O.
    """

    def __init__(self, num_followers: int, num_obstacles: int) -> None:
        shape = (num_followers, num_obstacles)
        self.prev_delta = np.zeros(shape)
        self.prev_delta_dot = np.zeros(shape)
        self.samples = np.zeros(shape, dtype=int)  # consecutive steps inside the region, this step included

    def reset(self) -> None:
        self.prev_delta[:] = 0.0
        self.prev_delta_dot[:] = 0.0
        self.samples[:] = 0

    def update(self, delta_m: np.ndarray, inside: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Record one step; return ``(delta_dot, delta_ddot)``, both (F, O) and 0 outside the region.

        Args:
            delta_m: (F, O) penetrations of this step (any value outside the region).
            inside: (F, O) bool, pair inside the region this step.
            dt_s: control period in seconds.
        """
        self.samples = np.where(inside, self.samples + 1, 0)
        delta_dot = np.where(self.samples >= 2, (delta_m - self.prev_delta) / dt_s, 0.0)
        delta_ddot = np.where(self.samples >= 3, (delta_dot - self.prev_delta_dot) / dt_s, 0.0)
        self.prev_delta = np.where(inside, delta_m, 0.0)
        self.prev_delta_dot = np.where(inside, delta_dot, 0.0)
        return delta_dot, delta_ddot


@dataclass(frozen=True)
class DeflectionResult:
    """One step of the obstacle impedance.

    Attributes:
        displacement_m: (F, 2) total ``u`` per follower, to add to its target.
        pair_displacement_m: (F, O) magnitude of each pair's contribution (0 outside the region).
        force_n: (F, O) ``F_n`` per pair (0 outside).
        inside: (F, O) bool, pair inside its deflection region.
    """

    displacement_m: np.ndarray
    pair_displacement_m: np.ndarray
    force_n: np.ndarray
    inside: np.ndarray


class ObstacleImpedance:
    """Stateful drone--obstacle impedance for F followers and O obstacles.

    Args:
        num_followers: F.
        deflection_radius_m: (O,) ``d_def`` per obstacle (its class's value).
        mass_kg, stiffness_n_per_m, damping_ns_per_m: (O,) drone--obstacle link per obstacle.
        config: settings.
    """

    def __init__(
        self,
        num_followers: int,
        deflection_radius_m: np.ndarray,
        mass_kg: np.ndarray,
        stiffness_n_per_m: np.ndarray,
        damping_ns_per_m: np.ndarray,
        config: ObstacleImpedanceConfig,
    ) -> None:
        self.config = config
        self.d_def = np.asarray(deflection_radius_m, float).reshape(1, -1)
        self.m = np.asarray(mass_kg, float).reshape(1, -1)
        self.k = np.asarray(stiffness_n_per_m, float).reshape(1, -1)
        self.d = np.asarray(damping_ns_per_m, float).reshape(1, -1)
        self.history = PairDifferences(num_followers, self.d_def.shape[1])

    def reset(self) -> None:
        self.history.reset()

    def step(self, dist_m: np.ndarray, normal: np.ndarray, dt_s: float) -> DeflectionResult:
        """One control step from (F, O) surface distances and (F, O, 2) outward normals of the targets."""
        inside = dist_m < self.d_def
        delta = np.where(inside, self.d_def - dist_m, 0.0)
        delta_dot, delta_ddot = self.history.update(delta, inside, dt_s)
        force = impedance_force_n(delta, delta_dot, delta_ddot, self.m, self.k, self.d, UNILATERAL)
        force = np.where(inside, force, 0.0)
        horizon = self.config.horizon_s if self.config.horizon_s is not None else dt_s
        magnitude = deflection_m(force, self.m, horizon)
        if self.config.cap_at_penetration:
            magnitude = np.clip(magnitude, -delta, delta)
        displacement = (magnitude[..., None] * normal).sum(axis=1)
        return DeflectionResult(displacement, np.abs(magnitude), force, inside)


def tangent_distance_m(
    points_m: np.ndarray, reference_m: np.ndarray, ref_dist_m: np.ndarray, ref_normal: np.ndarray
) -> np.ndarray:
    """(F, O) signed distance of (F, 2) points to each obstacle's tangent line at the reference points.

    ``ref_dist_m`` (F, O) and ``ref_normal`` (F, O, 2) are the obstacles' distances and outward normals at the
    (F, 2) ``reference_m``; the result is ``ref_dist + (point - reference) . normal`` (for a convex footprint
    never more than the true distance).
    """
    step = np.asarray(points_m, float)[:, None, :2] - np.asarray(reference_m, float)[:, None, :2]
    return ref_dist_m + (step * ref_normal).sum(axis=2)


def keep_clear(
    targets_m: np.ndarray,
    followers_m: np.ndarray,
    dist_m: np.ndarray,
    normal: np.ndarray,
    clearance_m: float | np.ndarray,
    iterations: int = 4,
    slide: np.ndarray | None = None,
    slide_cap_m: float = 0.0,
    fallback_clearance_m: float | np.ndarray | None = None,
) -> np.ndarray:
    """Project (F, 2) targets onto the followers' safe half-planes (see the module docstring).

    When the half-planes of several obstacles leave no room for a target (a follower in a pocket narrower than
    twice the clearance), the target is projected again with ``fallback_clearance_m`` when given; where that
    leaves no room either (or none is given), the follower holds: its target becomes its own position,
    projected the same way if that is feasible, as it is otherwise.

    Args:
        targets_m: (F, 2) final targets.
        followers_m: (F, 2) measured follower positions.
        dist_m, normal: (F, O) distances and (F, O, 2) outward normals of the obstacles at ``followers_m``.
        clearance_m: required distance of each target from each tangent line: one for all, or (O,) one per
            constraint; 0 everywhere disables the projection.
        iterations: sweeps over the violated obstacles, each projected in turn (several can be close at once).
        slide: optional (F, O) bool, constraint ``o`` may be gone around by follower ``j`` (the target itself
            is clear of that obstacle, so the obstacle only blocks the way). Of the constraints that cut the
            target deepest, the deepest slidable one moves the projected target along the tangent line by
            ``min(depth, slide_cap_m)`` towards the target's side (counter-clockwise when it lies straight
            behind), and the projection runs again.
        slide_cap_m: largest slide per call in metres (0 = no sliding).
        fallback_clearance_m: the smaller clearance (like ``clearance_m``) a target with no room is projected
            with before its follower holds.

    Returns:
        (F, 2) projected targets (a new array).
    """
    out = np.asarray(targets_m, float)[:, :2].copy()
    clearance_m = np.broadcast_to(np.asarray(clearance_m, float), dist_m.shape[1:])
    if dist_m.shape[1] == 0 or not (clearance_m > 0.0).any():
        return out
    x = np.asarray(followers_m, float)[:, :2]
    wanted = out.copy()
    out = _project_half_planes(out, x, dist_m, normal, clearance_m, iterations)
    if slide is not None and slide_cap_m > 0.0:
        depth = np.where(slide, clearance_m - tangent_distance_m(wanted, x, dist_m, normal), 0.0)  # (F, O)
        worst = np.argmax(depth, axis=1)
        rows = np.arange(out.shape[0])
        amount = np.minimum(depth[rows, worst], slide_cap_m)
        if (amount > 1e-9).any():
            n = normal[rows, worst]  # (F, 2) outward normal of the deepest slidable constraint
            tangent = np.stack([-n[:, 1], n[:, 0]], axis=1)  # counter-clockwise around the obstacle
            side = np.where(((wanted - x) * tangent).sum(axis=1) < 0.0, -1.0, 1.0)
            out += np.maximum(amount, 0.0)[:, None] * side[:, None] * tangent
            out = _project_half_planes(out, x, dist_m, normal, clearance_m, iterations)
    stuck = (tangent_distance_m(out, x, dist_m, normal) < clearance_m - 1e-6).any(axis=1)
    if stuck.any() and fallback_clearance_m is not None:
        out[stuck] = keep_clear(
            wanted[stuck],
            x[stuck],
            dist_m[stuck],
            normal[stuck],
            fallback_clearance_m,
            iterations,
            None if slide is None else slide[stuck],
            slide_cap_m,
        )
    elif stuck.any():
        xs, ds, ns = x[stuck], dist_m[stuck], normal[stuck]
        hold = _project_half_planes(xs, xs, ds, ns, clearance_m, iterations)
        still = (tangent_distance_m(hold, xs, ds, ns) < clearance_m - 1e-6).any(axis=1)
        hold[still] = xs[still]
        out[stuck] = hold
    return out


def _project_half_planes(
    points: np.ndarray,
    followers: np.ndarray,
    dist_m: np.ndarray,
    normal: np.ndarray,
    clearance_m: np.ndarray,
    iterations: int,
) -> np.ndarray:
    out = points.copy()
    for _ in range(iterations):
        d = tangent_distance_m(out, followers, dist_m, normal)
        violated = np.flatnonzero((d < clearance_m - 1e-9).any(axis=0))
        if violated.size == 0:
            break
        for o in violated:  # one obstacle at a time: opposing half-planes converge instead of overshooting
            d_o = dist_m[:, o] + ((out - followers) * normal[:, o]).sum(axis=1)
            out += np.maximum(clearance_m[o] - d_o, 0.0)[:, None] * normal[:, o]
    return out
