"""The controller's prediction of the walkers, as the flight loop's re-planning reads it."""

import numpy as np

from impedance_diffusion.control.controller import ControllerConfig, SwarmController
from impedance_diffusion.swarm_state import SwarmState
from impedance_diffusion.world.obstacle_field import ObstacleField
from impedance_diffusion.world.scenario import Obstacle
from tests.unit.control.followers.test_hysteresis import table

OBSTACLES = (
    Obstacle("h", "human", 2.0, 3.0, radius_m=0.25),
    Obstacle("c", "cylinder", 0.3, 3.2, radius_m=0.1),
)


def _controller() -> SwarmController:
    return SwarmController(
        ObstacleField(OBSTACLES),
        np.array([[0.5, 0.5], [3.0, 0.5]]),
        table(),
        np.deg2rad([90.0, 270.0]),
        1.0,
        ControllerConfig(),
    )


def _state(t_s: float) -> SwarmState:
    pos = np.array([[0.5, 0.5, 1.0], [0.5, 1.0, 1.0], [0.5, 0.1, 1.0]])
    return SwarmState(pos, np.zeros_like(pos), t_s)


def _walked(ctl: SwarmController, vy_m_s: float, seconds: float) -> np.ndarray:
    """Step ``ctl`` while the person walks along x = 2.0 from y = 3.0 at ``vy_m_s``; their centres now."""
    ctl.reset(_state(0.0))
    centres = np.array([[2.0, 3.0], [0.3, 3.2]])
    for k in range(int(seconds * 24)):
        t = k / 24
        centres = np.array([[2.0, 3.0 + vy_m_s * t], [0.3, 3.2]])
        ctl.step(_state(t), centres)
    return centres


def test_a_walker_is_predicted_along_their_way_and_a_standing_obstacle_stays():
    ctl = _controller()
    centres = _walked(ctl, -0.5, 1.5)
    ahead = ctl.walkers_ahead_m(centres, 2.0)
    assert ahead.shape == (20, 2, 2)
    walker = ahead[:, 0]
    assert np.allclose(walker[:, 0], 2.0, atol=0.02)
    assert np.all(np.diff(walker[:, 1]) < 0.0)  # down their way, ...
    assert abs((centres[0, 1] - walker[-1, 1]) - 0.5 * 2.0) < 0.15  # ... at about their speed
    assert np.allclose(ahead[:, 1], centres[1])  # the pole does not move


def test_nothing_is_predicted_when_nobody_walks_or_for_no_time():
    ctl = _controller()
    centres = _walked(ctl, 0.0, 1.0)
    assert ctl.walkers_ahead_m(centres, 2.0) is None
    centres = _walked(ctl, -0.5, 1.0)
    assert ctl.walkers_ahead_m(centres, 0.0) is None
