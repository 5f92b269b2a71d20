"""The one "approach speed towards a surface <= bound" primitive, read by every stage that bounds one.

A velocity ``v`` approaches a surface whose unit normal ``n`` points away from it (towards the drone) at
``u = -v . n``. :func:`limit_approach` caps ``u`` at a bound by removing the excess along ``n``: the
tangential component and any receding motion are untouched, and a bound below zero asks the velocity to
recede at least that fast. The braking check (:mod:`~impedance_diffusion.control.braking`), the per-class
speed limits and the people's separation (:mod:`~impedance_diffusion.control.people`) and gap acceptance's
hold before a lane all cap approach speeds with it; where capping one surface would break another's bound
(a narrow gap), :func:`scale_within` gives the factor that brings the whole velocity within every bound.
"""

from __future__ import annotations

import numpy as np


def approach_speed_m_s(velocity_m_s: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """(...,) speed of (..., 2) velocities towards surfaces with (..., 2) outward unit normals (< 0: receding)."""
    v = np.asarray(velocity_m_s, float)[..., :2]
    n = np.asarray(normal, float)[..., :2]
    return -(v * n).sum(axis=-1)


def limit_approach(velocity_m_s: np.ndarray, normal: np.ndarray, bound_m_s: np.ndarray | float) -> np.ndarray:
    """(..., 2) velocities whose approach speed towards each surface is at most ``bound_m_s``.

    Args:
        velocity_m_s: (..., 2) velocities.
        normal: (..., 2) unit normals pointing away from the surfaces.
        bound_m_s: (...,) largest approach speed, m/s (below zero: recede at least that fast).

    Returns:
        (..., 2) a new array: ``v + max(-v . n - bound, 0) n``.
    """
    v = np.array(velocity_m_s, float)[..., :2]
    n = np.asarray(normal, float)[..., :2]
    excess = np.maximum(approach_speed_m_s(v, n) - np.asarray(bound_m_s, float), 0.0)
    return v + excess[..., None] * n


def scale_within(approach_m_s: np.ndarray, bound_m_s: np.ndarray, tolerance_m_s: float = 0.0) -> np.ndarray:
    """(...,) factor in [0, 1] that brings every approach speed (..., O) within its bound (..., O) when the
    velocity is scaled as a whole (1 where every bound holds to ``tolerance_m_s``; 0 where a bound is below
    zero and the velocity approaches)."""
    u = np.asarray(approach_m_s, float)
    b = np.asarray(bound_m_s, float)
    over = u > b + tolerance_m_s
    ratio = np.where(over, b / np.where(over, u, 1.0), 1.0)
    if ratio.shape[-1] == 0:
        return np.ones(ratio.shape[:-1])
    return np.clip(ratio.min(axis=-1), 0.0, 1.0)


def limit_to_bounds(
    velocity_m_s: np.ndarray, normal: np.ndarray, bound_m_s: np.ndarray, passes: int = 3
) -> np.ndarray:
    """(2,) one velocity within the approach bounds of O surfaces at once.

    Each pass caps the surface with the largest excess (:func:`limit_approach`); where ``passes`` leave a
    bound broken (a narrow gap, where capping one surface pushes towards another), the velocity is scaled
    down as a whole (:func:`scale_within`; to a stop where a bound is below zero).

    Args:
        velocity_m_s: (2,) the velocity.
        normal: (O, 2) unit normals pointing away from the surfaces.
        bound_m_s: (O,) largest approach speed towards each.
    """
    v = np.array(velocity_m_s, float)[:2]
    n = np.asarray(normal, float).reshape(-1, 2)
    bound = np.asarray(bound_m_s, float).reshape(-1)
    if bound.size == 0:
        return v
    for _ in range(passes):
        excess = approach_speed_m_s(v[None], n) - bound  # (O,) approach speed above the bound
        i = int(np.argmax(excess))
        if excess[i] <= 1e-9:
            return v
        v = limit_approach(v, n[i], bound[i])
    return v * float(scale_within(approach_speed_m_s(v[None], n), bound, 1e-9))


def nearest_within_bounds(velocity_m_s: np.ndarray, normal: np.ndarray, bound_m_s: np.ndarray) -> np.ndarray:
    """(2,) the velocity nearest to ``velocity_m_s`` whose approach speed towards each of O surfaces is within
    its bound (an exact 2-D projection onto the O half-planes ``-v . n_i <= b_i``).

    Where capping one surface pushes towards another (a drone between two people), this finds the way that
    keeps clear of both (say, receding from both at once), which the one-at-a-time passes of
    :func:`limit_to_bounds` cannot. Where no candidate (the velocity asked, its cap at each surface, the corners
    of two bounds) keeps every bound, the candidate that breaks the worst bound least is taken.

    Args:
        velocity_m_s: (2,) the velocity asked.
        normal: (O, 2) unit normals pointing away from the surfaces.
        bound_m_s: (O,) largest approach speed towards each.
    """
    v = np.asarray(velocity_m_s, float)[:2]
    n = np.asarray(normal, float).reshape(-1, 2)
    b = np.asarray(bound_m_s, float).reshape(-1)
    candidates = [v] + [limit_approach(v, n[i], b[i]) for i in range(b.size)]
    for i in range(b.size):  # the corners where two bounds hold with equality: -n_i . x = b_i
        for j in range(i + 1, b.size):
            a = -np.stack([n[i], n[j]])
            if abs(np.linalg.det(a)) > 1e-9:
                candidates.append(np.linalg.solve(a, np.array([b[i], b[j]])))
    cands = np.array(candidates)
    worst = (approach_speed_m_s(cands[:, None, :], n[None]) - b[None]).max(axis=1) if b.size else np.zeros(1)
    cost = np.hypot(*(cands - v).T)
    ok = worst <= 1e-9
    k = int(np.argmin(np.where(ok, cost, np.inf))) if ok.any() else int(np.argmin(worst))
    return cands[k].copy()


def limit_speed(velocity_m_s: np.ndarray, max_speed_m_s: np.ndarray | float) -> np.ndarray:
    """(..., 2) velocities scaled down (direction kept) to at most ``max_speed_m_s`` (...,) (a new array)."""
    v = np.array(velocity_m_s, float)[..., :2]
    speed = np.hypot(v[..., 0], v[..., 1])
    top = np.broadcast_to(np.asarray(max_speed_m_s, float), speed.shape)
    over = speed > top
    if v.ndim == 1:
        return v * (float(top) / float(speed)) if over else v
    v[over] = v[over] * (top[over] / speed[over])[:, None]
    return v
