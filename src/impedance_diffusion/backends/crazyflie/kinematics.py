"""Ideal kinematics of one Crazyflie, world frame: what a dry run assumes the drones do with each command.

High-level moves (take-off, go-to, land) go in a straight line at constant speed and end exactly at their
target; a low-level position setpoint is tracked as a first-order lag of time constant ``time_constant_s``.
"""

from __future__ import annotations

import math

import numpy as np


class IdealDrone:
    """One drone's position and velocity as functions of time (seconds on the caller's clock)."""

    def __init__(self, position_m: np.ndarray, time_constant_s: float = 0.15) -> None:
        self.time_constant_s = float(time_constant_s)
        self._mode = "idle"
        self._t0_s = 0.0
        self._p0_m = np.asarray(position_m, float).copy()  # (3,)
        self._target_m = self._p0_m.copy()
        self._duration_s = 0.0

    def state(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,) m, velocity (3,) m/s) at ``t_s``."""
        dt = max(float(t_s) - self._t0_s, 0.0)
        gap = self._target_m - self._p0_m
        if self._mode == "move":
            if dt >= self._duration_s:
                return self._target_m.copy(), np.zeros(3)
            return self._p0_m + gap * (dt / self._duration_s), gap / self._duration_s
        if self._mode == "track":
            decay = math.exp(-dt / self.time_constant_s)
            return self._target_m - gap * decay, gap * decay / self.time_constant_s
        return self._p0_m.copy(), np.zeros(3)

    def move_to(self, target_m: np.ndarray, duration_s: float, t_s: float) -> None:
        """High-level move: a straight line from where it is at ``t_s`` to ``target_m`` in ``duration_s``."""
        self._restart(t_s, target_m, "move")
        self._duration_s = max(float(duration_s), 1e-9)

    def track(self, setpoint_m: np.ndarray, t_s: float) -> None:
        """Low-level position setpoint from ``t_s`` on."""
        self._restart(t_s, setpoint_m, "track")

    def stop(self, t_s: float) -> None:
        """Motors off: it stays where it is at ``t_s`` (on the floor after a landing)."""
        self._restart(t_s, self.state(t_s)[0], "idle")

    def _restart(self, t_s: float, target_m: np.ndarray, mode: str) -> None:
        self._p0_m = self.state(t_s)[0]
        self._t0_s = float(t_s)
        self._target_m = np.asarray(target_m, float).copy()
        self._mode = mode
