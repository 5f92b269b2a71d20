"""What the controller assumes about the drones it flies: one :class:`DroneModel` read by every stage.

The drone's position loop is a second-order system (w_n, zeta) whose steady lag behind a setpoint moving at
speed v is ``2 zeta / w_n * v``: the simulator's 3.3 rad/s and 0.74 give ``tracking_lag_s`` = 0.45 s. The
controller reads that lag wherever it predicts where a drone will be (the leader's feed-forward and reference
lead, its braking reaction, a follower's target read as a velocity, the moving obstacles' look-ahead), and one
braking deceleration wherever it plans a stop or a speed-up (the goal approach, the braking check, the yields'
stopping trajectories, a lane crossing's speed-up), and one acceleration limit on the leader's velocity command
(which the flight export's time law also reads).
"""

from __future__ import annotations

from dataclasses import dataclass

from impedance_diffusion.validation import check_fields, check_positive


@dataclass(frozen=True)
class DroneModel:
    """The drones as the controller sees them.

    Attributes:
        tracking_lag_s: steady lag ``2 zeta / w_n`` of the drone's position tracking, s (0.45).
        braking_m_s2: deceleration (and acceleration) a drone is assumed to brake and speed up at, m/s^2 (2.0).
        max_accel_m_s2: limit on the change of the leader's velocity command between steps (divided by the
            period), and the acceleration of an exported trajectory's time law, m/s^2 (4.5).
        radius_m: body radius of a drone (Crazyflie 2.1, as ``SimulatorConfig.drone_radius_m``): a clearance
            counted surface to surface keeps this much more from the drone's centre, m (0.05).
    """

    tracking_lag_s: float = 0.45
    braking_m_s2: float = 2.0
    max_accel_m_s2: float = 4.5
    radius_m: float = 0.05

    def __post_init__(self) -> None:
        check_fields(self, check_positive, ("tracking_lag_s", "braking_m_s2", "max_accel_m_s2", "radius_m"))
