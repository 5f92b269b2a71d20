"""Crazyflie tracking model and the embedded simulator backend."""

import math

import numpy as np
import pytest

from impedance_diffusion.backends.base import Backend, CollisionReporter, GroundTruthSource
from impedance_diffusion.errors import BackendError, ConfigError
from impedance_diffusion.sim.dynamics import DynamicsConfig, tracking_step
from impedance_diffusion.sim.simulator import SimulatedBackend, SimulatorConfig
from impedance_diffusion.world.scenario import Arena, Motion, Obstacle, Scenario

H = 1 / 240


def simulate(cfg: DynamicsConfig, setpoint, seconds: float, silence_from: float | None = None):
    pos, vel = np.array([[0.0, 0.0, 1.0]]), np.zeros((1, 3))
    trace = []
    for i in range(int(seconds / H)):
        silence = None if silence_from is None else np.array([max(0.0, i * H - silence_from)])
        pos, vel = tracking_step(pos, vel, np.asarray(setpoint, float)[None], silence, H, cfg)
        trace.append((pos[0].copy(), vel[0].copy()))
    return trace


def test_step_response_is_second_order_with_configured_overshoot():
    cfg = DynamicsConfig(max_speed_m_s=100.0, max_accel_m_s2=1000.0)
    trace = simulate(cfg, [0.1, 0.0, 1.0], 6.0)
    x = np.array([p[0] for p, _ in trace])
    zeta = 0.74
    overshoot = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert x.max() / 0.1 - 1 == pytest.approx(overshoot, abs=0.005)  # 3.2 %
    t_peak = (np.argmax(x) + 1) * H
    assert t_peak == pytest.approx(math.pi / (3.3 * math.sqrt(1 - zeta**2)), abs=0.02)
    assert x[-1] == pytest.approx(0.1, abs=1e-4)


def test_speed_and_acceleration_limits_hold():
    cfg = DynamicsConfig(max_speed_m_s=1.0, max_accel_m_s2=2.0)
    trace = simulate(cfg, [5.0, 0.0, 1.0], 4.0)
    speeds = np.array([np.linalg.norm(v) for _, v in trace])
    assert speeds.max() == pytest.approx(1.0, abs=1e-9)
    acc = np.diff(np.concatenate([[0.0], speeds])) / H
    assert acc.max() <= 2.0 + 1e-6


def test_firmware_levels_then_cuts_motors_without_setpoints():
    cfg = DynamicsConfig()
    pos, vel = np.array([[0.0, 0.0, 1.0]]), np.array([[1.0, 0.0, 0.0]])
    # 0.6 s of silence: levelled, coasting with drag, no position control towards the (stale) setpoint
    for i in range(int(0.1 / H)):
        pos, vel = tracking_step(pos, vel, np.array([[0.0, 0.0, 1.0]]), np.array([0.6 + i * H]), H, cfg)
    assert vel[0, 0] == pytest.approx(math.exp(-0.5 * 0.1), rel=2e-3) and pos[0, 2] == pytest.approx(1.0)
    # after 2 s the motors stop: it falls and stays on the floor
    for i in range(int(1.0 / H)):
        pos, vel = tracking_step(pos, vel, np.array([[0.0, 0.0, 1.0]]), np.array([2.1 + i * H]), H, cfg)
    assert pos[0, 2] == 0.0 and not vel.any()


def test_floor_stops_only_downward_motion_while_the_motors_run():
    pos, vel = np.array([[0.0, 0.0, 0.0]]), np.zeros((1, 3))
    for _ in range(240):
        pos, vel = tracking_step(pos, vel, np.array([[0.5, 0.0, 0.0]]), None, H, DynamicsConfig())
    assert pos[0, 0] == pytest.approx(0.5, abs=0.02) and pos[0, 2] == 0.0


def empty_scenario(obstacles=()):
    return Scenario("s", Arena(3.5, 3.5, 1.0), tuple(obstacles), (0.5, 0.5), (3.0, 3.0))


def test_simulator_implements_the_backend_protocols():
    sim = SimulatedBackend(empty_scenario(), 3)
    assert (
        isinstance(sim, Backend) and isinstance(sim, CollisionReporter) and isinstance(sim, GroundTruthSource)
    )
    with pytest.raises(BackendError, match="reset"):
        sim.read_poses()
    with pytest.raises(ConfigError, match="rng"):
        SimulatedBackend(empty_scenario(), 3, SimulatorConfig(pose_noise_m=0.001))


def test_simulator_tracks_setpoints_at_the_physics_rate():
    sim = SimulatedBackend(empty_scenario(), 2)
    start = np.array([[1.0, 1.0, 1.0], [1.5, 1.0, 1.0]])
    sim.reset(start)
    for _ in range(24 * 5):
        sim.send_setpoints(start + [0.5, 0.0, 0.0])  # a stream of setpoints keeps the firmware flying
        sim.advance(1 / 24)
    reading = sim.read_poses()
    assert reading.t_s == pytest.approx(5.0) and sim.physics_steps == 1200
    np.testing.assert_allclose(reading.pos_m, start + [0.5, 0.0, 0.0], atol=1e-3)
    with pytest.raises(BackendError, match="shape"):
        sim.send_setpoints(np.zeros((3, 3)))


def test_latency_noise_and_dropout():
    sim = SimulatedBackend(empty_scenario(), 1, SimulatorConfig(latency_s=0.1))
    sim.reset(np.array([[1.0, 1.0, 1.0]]))
    for _ in range(24):
        sim.send_setpoints(np.array([[2.0, 1.0, 1.0]]))
        sim.advance(1 / 24)
    reading = sim.read_poses()
    assert reading.t_s == pytest.approx(1.0 - 0.1, abs=H / 2)
    assert reading.pos_m[0, 0] < sim.true_poses().pos_m[0, 0]

    noisy = SimulatedBackend(
        empty_scenario(), 1, SimulatorConfig(pose_noise_m=0.01), np.random.default_rng(1)
    )
    noisy.reset(np.array([[1.0, 1.0, 1.0]]))
    samples = np.array([noisy.read_poses().pos_m[0] for _ in range(2000)])
    assert samples.std(axis=0) == pytest.approx([0.01] * 3, rel=0.1)

    lossy = SimulatedBackend(
        empty_scenario(), 1, SimulatorConfig(dropout_probability=1.0), np.random.default_rng(1)
    )
    lossy.reset(np.array([[1.0, 1.0, 1.0]]))
    first = lossy.read_poses()
    lossy.advance(0.5)
    assert lossy.read_poses() is first  # every later frame is lost: the reading ages


def test_contacts_with_obstacles_and_between_drones_are_reported_once_per_onset():
    sc = empty_scenario([Obstacle("pole", "cylinder", 2.0, 1.0, radius_m=0.1)])
    sim = SimulatedBackend(sc, 2)
    sim.reset(np.array([[1.0, 1.0, 1.0], [1.0, 2.0, 1.0]]))
    for _ in range(24 * 3):  # drone 0 flies into the pole and stays there
        sim.send_setpoints(np.array([[2.0, 1.0, 1.0], [1.0, 2.0, 1.0]]))
        sim.advance(1 / 24)
    events = sim.collisions()
    assert [(e.drone, e.kind, e.other, e.obstacle_class) for e in events] == [
        (0, "obstacle", "pole", "cylinder")
    ]
    assert 0.0 <= events[0].penetration_m < 0.01
    # onset time: the body (0.05 m) touches the surface 0.85 m from the start
    assert 0.3 < events[0].t_s < 1.5
    for _ in range(24 * 3):
        sim.send_setpoints(np.array([[1.0, 2.0, 1.0], [1.0, 2.0, 1.0]]))
        sim.advance(1 / 24)
    kinds = [e.kind for e in sim.collisions()]
    assert kinds == ["obstacle", "drone"]


def test_moving_obstacles_follow_their_motion():
    human = Obstacle("h", "human", 1.0, 1.0, radius_m=0.25, motion=Motion(((2.0, 1.0),), 0.5, loop=False))
    sim = SimulatedBackend(empty_scenario([human]), 1)
    sim.reset(np.array([[0.3, 3.0, 1.0]]))
    for _ in range(24):
        sim.advance(1 / 24)
    np.testing.assert_allclose(sim.read_obstacle_positions(), [[1.5, 1.0]], atol=1e-9)


def test_dynamics_config_validation():
    with pytest.raises(ConfigError, match="cut_motors_after_s"):
        DynamicsConfig(level_after_s=1.0, cut_motors_after_s=0.5)
    with pytest.raises(ConfigError, match="dropout_probability"):
        SimulatorConfig(dropout_probability=1.5)
