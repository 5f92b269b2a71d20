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
