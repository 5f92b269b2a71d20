"""The one pose type of the swarm, passed from a backend through the safety layer to the controller.

It sits below ``backends/``, ``sim/`` and ``control/`` so that none of them imports another for it. Drone
index 0 is the leader; indices 1..N-1 are the followers, in the order of the scenario's formation angles.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from impedance_diffusion.errors import field_error


@dataclass(frozen=True)
class SwarmState:
    """Poses of the whole swarm at one instant, as a backend measured them (or knows them: ground truth).

    Attributes:
        pos_m: (N, 3) positions in metres.
        vel_m_s: (N, 3) velocities in m/s.
        t_s: time of the measurement in seconds, in the backend's clock (``Backend.now_s``).
    """

    pos_m: np.ndarray
    vel_m_s: np.ndarray
    t_s: float

    def __post_init__(self) -> None:
        pos = np.asarray(self.pos_m, float)
        vel = np.asarray(self.vel_m_s, float)
        if pos.ndim != 2 or pos.shape[1] != 3:
            raise field_error("SwarmState", "pos_m", pos.shape, "must have shape (N, 3)")
        if vel.shape != pos.shape:
            raise field_error("SwarmState", "vel_m_s", vel.shape, f"must have the shape of pos_m {pos.shape}")
        if (
            isinstance(self.t_s, bool)
            or not isinstance(self.t_s, numbers.Real)
            or not math.isfinite(self.t_s)
        ):
            raise field_error("SwarmState", "t_s", self.t_s, "must be a finite number")
        object.__setattr__(self, "pos_m", pos)
        object.__setattr__(self, "vel_m_s", vel)
        object.__setattr__(self, "t_s", float(self.t_s))

    @property
    def num_drones(self) -> int:
        """N, leader included."""
        return int(self.pos_m.shape[0])

    def age_s(self, now_s: float) -> float:
        """Seconds between the measurement and ``now_s`` (same clock); what the pose watchdog checks."""
        return float(now_s) - self.t_s
