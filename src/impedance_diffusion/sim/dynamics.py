"""Crazyflie setpoint tracking as a second-order system, vectorised over the swarm.

A Crazyflie 2.1 flying position setpoints behaves like ``x'' = w_n^2 (x_sp - x) - 2 zeta w_n x'`` (natural
frequency about 3.3 rad/s, damping ratio about 0.74), with its acceleration and speed bounded by what the
motors and the firmware allow. The firmware also guards against a silent radio: after ``level_after_s``
without a setpoint the drone levels out (no position control: it coasts, slowed by drag), and after
``cut_motors_after_s`` the motors stop and it falls to the floor. The integration is semi-implicit Euler at
the physics rate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from impedance_diffusion.errors import field_error
from impedance_diffusion.validation import check_fields, check_non_negative, check_positive

GRAVITY_M_S2 = 9.81


@dataclass(frozen=True)
class DynamicsConfig:
    """Tracking model of one drone.

    Attributes:
        natural_frequency_rad_s: ``w_n``.
        damping_ratio: ``zeta``.
        max_speed_m_s: speed bound.
        max_accel_m_s2: acceleration bound (horizontal and vertical together).
        drag_per_s: linear drag while levelled (no position control), 1/s.
        level_after_s: setpoint silence before the drone levels out.
        cut_motors_after_s: setpoint silence before the motors stop.
    """

    natural_frequency_rad_s: float = 3.3
    damping_ratio: float = 0.74
    max_speed_m_s: float = 3.0
    max_accel_m_s2: float = 6.0
    drag_per_s: float = 0.5
    level_after_s: float = 0.5
    cut_motors_after_s: float = 2.0

    def __post_init__(self) -> None:
        positive = (
            "natural_frequency_rad_s",
            "damping_ratio",
            "max_speed_m_s",
            "max_accel_m_s2",
            "level_after_s",
            "cut_motors_after_s",
        )
        check_fields(self, check_positive, positive)
        check_fields(self, check_non_negative, ("drag_per_s",))
        if self.cut_motors_after_s < self.level_after_s:
            raise field_error(
                "DynamicsConfig",
                "cut_motors_after_s",
                self.cut_motors_after_s,
                f"must be >= level_after_s ({self.level_after_s})",
            )

    @property
    def ramp_lag_s(self) -> float:
        """Steady lag ``2 zeta / w_n`` (s) behind a setpoint moving at constant velocity."""
        return 2.0 * self.damping_ratio / self.natural_frequency_rad_s


def _clip_norm(v: np.ndarray, limit: float) -> np.ndarray:
    """Scale rows of (N, 3) ``v`` down to norm ``limit``; returns ``v`` itself when no row exceeds it."""
    sq = (v * v).sum(axis=1)
    if sq.max() <= limit * limit:
        return v
    return v * np.minimum(1.0, limit / np.sqrt(np.maximum(sq, 1e-24)))[:, None]


def tracking_step(
    pos_m: np.ndarray,
    vel_m_s: np.ndarray,
    setpoint_m: np.ndarray,
    silence_s: np.ndarray | None,
    dt_s: float,
    config: DynamicsConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """Advance every drone by ``dt_s``.

    Args:
        pos_m, vel_m_s: (N, 3) state.
        setpoint_m: (N, 3) last position setpoint of each drone.
        silence_s: (N,) time since each drone's last setpoint (selects tracking / levelled / motors off); None
            when every drone got a setpoint within ``level_after_s`` (the common case, skips the check).
        dt_s: physics step.
        config: model.

    Returns:
        The new ``(pos_m, vel_m_s)``; the floor (z = 0) stops downward motion, and a drone whose motors are
        off stops there.
    """
    wn, zeta = config.natural_frequency_rad_s, config.damping_ratio
    acc = _clip_norm(wn * wn * (setpoint_m - pos_m) - (2.0 * zeta * wn) * vel_m_s, config.max_accel_m_s2)
    if silence_s is not None and silence_s.max() > config.level_after_s:
        levelled = (silence_s > config.level_after_s)[:, None]
        off = (silence_s > config.cut_motors_after_s)[:, None]
        coast = -config.drag_per_s * vel_m_s
        fall = coast + np.array([0.0, 0.0, -GRAVITY_M_S2])
        acc = np.where(off, fall, np.where(levelled, coast, acc))
    vel = _clip_norm(vel_m_s + acc * dt_s, config.max_speed_m_s)
    pos = pos_m + vel * dt_s
    if pos[:, 2].min() <= 0.0:  # the floor: no downward motion; a drone with its motors off lies still
        grounded = pos[:, 2] <= 0.0
        pos[grounded, 2] = 0.0
        vel = vel.copy()
        vel[grounded, 2] = np.maximum(vel[grounded, 2], 0.0)
        if silence_s is not None:
            vel[grounded & (silence_s > config.cut_motors_after_s)] = 0.0
    return pos, vel
