"""Braking-distance check of the leader's velocity command near standing obstacles.

A drone flying at ``u`` towards a surface needs ``u t_r + u^2 / (2 a)`` to stop: it goes on for its reaction
(tracking) time ``t_r``, then brakes at deceleration ``a``. The check bounds the command's approach speed
towards each standing obstacle (its component along the inward surface normal) so that this distance fits in
the clearance left above a margin:

``u_i = -v . n_i <= u_max(d_i)`` with ``u_max t_r + u_max^2 / (2 a) = max(d_i - margin, 0)``

where ``d_i`` is the surface distance of the drone's centre from obstacle ``i`` and ``n_i`` the unit normal
pointing away from it. The excess approach speed is removed along ``n_i`` (the drone keeps sliding along the
surface at its tangential speed); where that leaves another obstacle's bound broken (a narrow gap), the whole
command is scaled down until every bound holds. People, walking or standing, are the people layer's
(:mod:`~impedance_diffusion.control.people`) and are not passed here (a plan through a narrow gap beside a
standing person would otherwise be held at its entrance).
"""

from __future__ import annotations

import numpy as np

from impedance_diffusion.control.approach import approach_speed_m_s, limit_approach, scale_within

#: Passes of the per-obstacle removal before the command is scaled as a whole.
_PASSES = 3


def stopping_distance_m(speed_m_s: float | np.ndarray, decel_m_s2: float) -> float | np.ndarray:
    """Distance (m) to stop from ``speed_m_s`` at a constant deceleration ``decel_m_s2`` (> 0)."""
    return np.square(speed_m_s) / (2.0 * decel_m_s2)


def allowed_approach_speed_m_s(
    dist_m: np.ndarray, decel_m_s2: float, margin_m: float, reaction_s: float = 0.0
) -> np.ndarray:
    """(O,) largest approach speed ``u`` that stops ``margin_m`` short of each surface ``dist_m`` (O,) away.

    ``u reaction_s + u^2 / (2 a) = max(d - margin, 0)``: the drone goes on at ``u`` for ``reaction_s`` (its
    tracking lag) before it brakes at ``a = decel_m_s2``.
    """
    room = np.maximum(np.asarray(dist_m, float).reshape(-1) - margin_m, 0.0)
    at = decel_m_s2 * reaction_s
    return np.sqrt(at * at + 2.0 * decel_m_s2 * room) - at


def limit_stopping_velocity(
    velocity_m_s: np.ndarray,
    dist_m: np.ndarray,
    normal: np.ndarray,
    decel_m_s2: float,
    margin_m: float,
    drone_velocity_m_s: np.ndarray | None = None,
    reaction_s: float = 0.0,
) -> np.ndarray:
    """(2,) ``velocity_m_s`` with its approach speed towards every obstacle within its stopping bound.

    Args:
        velocity_m_s: (2,) velocity command.
        dist_m: (O,) surface distances of the drone's centre from the standing obstacles.
        normal: (O, 2) unit normals pointing away from each obstacle.
        decel_m_s2: deceleration the drone can brake at.
        margin_m: surface distance of the drone's centre left when it has stopped.
        drone_velocity_m_s: (2,) the drone's measured velocity; where its own approach speed is above the
            bound, the command's bound is lowered by that excess (below zero: the command pulls the drone
            away), so the setpoint brakes the drone's momentum and not only the command's.
        reaction_s: time the drone goes on before it brakes (see :func:`allowed_approach_speed_m_s`).

    Returns:
        (2,) the command, unchanged where every bound holds.
    """
    v = np.asarray(velocity_m_s, float)[:2].copy()
    d = np.asarray(dist_m, float).reshape(-1)
    if d.size == 0:
        return v
    n = np.asarray(normal, float).reshape(-1, 2)
    allowed = allowed_approach_speed_m_s(d, decel_m_s2, margin_m, reaction_s)
    if drone_velocity_m_s is not None:
        drone_approach = approach_speed_m_s(np.asarray(drone_velocity_m_s, float)[None, :2], n)
        allowed = allowed - np.maximum(drone_approach - allowed, 0.0)
    for _ in range(_PASSES):
        excess = approach_speed_m_s(v[None], n) - allowed  # (O,) approach speed above the bound
        i = int(np.argmax(excess))
        if excess[i] <= 1e-9:
            return v
        v = limit_approach(v, n[i], allowed[i])
    # a narrow gap: scale down as a whole (to a stop where a bound is below zero)
    return v * float(scale_within(approach_speed_m_s(v[None], n), allowed, 1e-9))
