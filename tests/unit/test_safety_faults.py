"""Faults the safety layer must land on, whatever the backend: each flight is compared with a normal one.

For every fault the protocol calls equal a normal flight's up to the fault, then ``land``, then nothing but
closing (no setpoint after the landing). Faults: a drone above the ceiling or below the floor, a non-finite
pose or setpoint, poses from the future, frozen positions, poses that lag for good, SIGTERM and SIGHUP.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
import time

import numpy as np
import pytest

from impedance_diffusion.backends.base import (
    FlightSignalInterrupt,
    FrozenPoseDetector,
    PoseWatchdog,
    SafetyConfig,
    SafetyLayer,
    SafetyStopError,
    safe_flight,
)
from impedance_diffusion.control.apf import APFConfig
from impedance_diffusion.control.controller import ControllerConfig, SwarmController
from impedance_diffusion.control.drone import DroneModel
from impedance_diffusion.errors import ConfigError
from impedance_diffusion.flight.loop import FlightConfig, fly
from impedance_diffusion.retrieval.parameters import ImpedanceParameters, LinkImpedance, ParameterTable
from impedance_diffusion.sim.simulator import SimulatedBackend, SimulatorConfig
from impedance_diffusion.swarm_state import SwarmState
from impedance_diffusion.world.scenario import Arena
from tests.unit.test_backend_conformance import CallRecorder, FakeBackend, scenario

DT_S = 1 / 24
FAULT_AT_S = 0.5
CLOSING = ["exit", "close"]  # what FakeBackend records after the last protocol call of a flight


def table() -> ParameterTable:
    link = ImpedanceParameters(LinkImpedance(1, 7, 3), LinkImpedance(1, 9, 5), 0.5, 0.65, 0.3)
    return ParameterTable({"cylinder": link})


#: The leader of these flights tracks its reference with the drone's lag, so the normal flight lasts long
#: enough (> FAULT_AT_S + 2 s) for every fault to happen well before its landing.
#: (the paper's plain attraction, no cruise floor and no braking profile onto the goal).
LAGGING = ControllerConfig(
    apf=APFConfig(feedforward_lag=False, cruise_speed_m_s=None, max_reference_lead_m=0.6),
    drone=DroneModel(max_accel_m_s2=3.0),
)


def config(**safety) -> FlightConfig:
    return FlightConfig(
        write_plots=False,
        write_animation=False,
        max_time_s=20.0,
        safety=SafetyConfig(**safety),
        controller=LAGGING,
    )


def fly_on(backend, cfg: FlightConfig | None = None):
    sc = scenario()
    return fly(sc, np.array([sc.start_m, sc.goal_m]), table(), cfg or config(), backend=backend)


class FaultyBackend(FakeBackend):
    """The conformance suite's fake drones, with one fault in what ``read_poses`` returns from ``at_s`` on."""

    def __init__(self, fault: str, at_s: float = FAULT_AT_S, num_drones: int = 3) -> None:
        super().__init__(num_drones)
        self.fault, self.at_s = fault, at_s
        self.frozen: SwarmState | None = None

    def read_poses(self) -> SwarmState:
        reading = super().read_poses()
        t = self.now_s()
        if t < self.at_s - 1e-9:
            return reading
        pos, vel = reading.pos_m.copy(), reading.vel_m_s.copy()
        if self.fault == "climb":  # drone 1 climbs at 10 m/s, on its way to 24 m
            pos[1, 2] = min(24.0, pos[1, 2] + 10.0 * (t - self.at_s + DT_S))
        elif self.fault == "fall":
            pos[2, 2] = 0.0
        elif self.fault == "nan_pose":
            pos[1, 0] = np.nan
        elif self.fault == "inf_velocity":
            vel[0, 1] = np.inf
        elif self.fault == "future":
            return SwarmState(pos, vel, t + 0.5)
        elif self.fault == "lag":  # between the hold timeout (0.25 s) and the abort age (1 s), for good
            return SwarmState(pos, vel, t - 0.5)
        elif self.fault == "frozen":
            self.frozen = self.frozen or SwarmState(pos, vel, t)
            return SwarmState(self.frozen.pos_m, vel, t)
        return SwarmState(pos, vel, reading.t_s)


@pytest.fixture(scope="module")
def normal_calls() -> list[str]:
    backend = FakeBackend(3)
    result = fly_on(backend)
    assert result.success and result.failure_reason is None
    assert (
        result.log.t_s[-1] > FAULT_AT_S + 2.0 - 0.1
    )  # the faults below happen well before the normal landing
    return backend.calls


def landing_step(calls: list[str], normal: list[str]) -> int:
    """Index of the control step at which the faulty flight landed, after checking the call sequence.

    The calls equal the normal flight's up to the landing, the landing comes before the normal one, and
    nothing but closing follows it.
    """
    assert "land" in calls, "the swarm was not landed"
    k = calls.index("land")
    assert calls[:k] == normal[:k]
    assert k < normal.index("land")
    assert calls[k:] == ["land", *CLOSING]
    return calls[:k].count("read_poses") - 2  # the first read is the controller's reset, then one per step


FAULT_STEP = round(FAULT_AT_S / DT_S)


@pytest.mark.parametrize(
    ("fault", "reason", "delay_steps"),
    [
        ("climb", "geofence_ceiling", 2),  # 1.42 m, 1.83 m, then 2.25 m: above the ceiling
        ("fall", "geofence_floor", 0),
        ("nan_pose", "non_finite", 0),
        ("inf_velocity", "non_finite", 0),
    ],
)
def test_fault_in_a_pose_lands_at_once(normal_calls, fault, reason, delay_steps):
    backend = FaultyBackend(fault)
    result = fly_on(backend)
    assert not result.success and result.failure_reason == reason
    assert result.metrics["failure_reason"] == reason
    assert landing_step(backend.calls, normal_calls) == FAULT_STEP + delay_steps  # the first faulty reading
    assert all(np.isfinite(s).all() for s in backend.sent)


def test_a_drone_climbing_towards_24_m_is_stopped_below_the_ceiling_plus_one_step(normal_calls):
    backend = FaultyBackend("climb")
    result = fly_on(backend)
    assert result.failure_reason == "geofence_ceiling"
    assert result.log.measured_pos_m[:, 1, 2].max() <= 2.0  # the reading above the ceiling is never flown on
    assert (result.log.setpoints_m[..., 2] <= SafetyConfig().max_altitude_m).all()


def test_a_non_finite_setpoint_is_never_sent_and_lands(normal_calls, monkeypatch):
    step = SwarmController.step
    count = {"n": 0}

    def poisoned(self, state, obstacles=None, obstacle_vel_m_s=None):
        out = step(self, state, obstacles, obstacle_vel_m_s)
        count["n"] += 1
        if count["n"] == FAULT_STEP + 1:
            out.setpoints_m[2, 1] = np.nan
        return out

    monkeypatch.setattr(SwarmController, "step", poisoned)
    backend = FakeBackend(3)
    result = fly_on(backend)
    assert result.failure_reason == "non_finite"
    k = backend.calls.index("land")
    assert backend.calls[k - 1] == "read_obstacle_positions"  # it stopped where the setpoints would be sent
    assert landing_step(backend.calls, normal_calls) == FAULT_STEP
    assert len(backend.sent) == FAULT_STEP and all(np.isfinite(s).all() for s in backend.sent)


@pytest.mark.parametrize(("fault", "detect_s"), [("future", 0.0), ("lag", 0.0), ("frozen", 0.5)])
def test_stale_poses_hold_then_land_after_the_bound(normal_calls, fault, detect_s):
    backend = FaultyBackend(fault)
    result = fly_on(backend)
    assert result.failure_reason == "stale_poses"
    step = landing_step(backend.calls, normal_calls)
    stale = result.log.stale
    onset = int(np.flatnonzero(stale)[0])
    assert abs(onset - (FAULT_STEP + detect_s / DT_S)) <= 2
    bound_steps = SafetyConfig().stale_bound_s / DT_S
    assert bound_steps <= step - onset <= bound_steps + 2  # landed once stale past the bound, not at timeout
    assert stale[onset:].all()
    held = result.log.setpoints_m[onset:]
    np.testing.assert_allclose(held, np.broadcast_to(held[0], held.shape))  # one hold position, kept


def test_a_longer_stale_bound_holds_longer(normal_calls):
    backend = FaultyBackend("lag")
    result = fly_on(backend, config(stale_bound_s=1.5))
    assert result.failure_reason == "stale_poses"
    onset = int(np.flatnonzero(result.log.stale)[0])
    assert landing_step(backend.calls, normal_calls) - onset >= 1.5 / DT_S


def test_a_normal_simulated_flight_with_pose_noise_is_never_stale():
    sc = scenario()
    cfg = FlightConfig(
        write_plots=False,
        write_animation=False,
        max_time_s=20.0,
        simulator=SimulatorConfig(pose_noise_m=0.002),
    )
    result = fly(sc, np.array([sc.start_m, sc.goal_m]), table(), cfg, rng=np.random.default_rng(3))
    assert result.success and not result.log.stale.any()


# -- the pieces ------------------------------------------------------------------------------------------


def test_watchdog_counts_a_pose_from_the_future_as_stale():
    dog = PoseWatchdog(SafetyConfig())
    reading = SwarmState(np.zeros((1, 3)), np.zeros((1, 3)), 10.0)
    assert dog.status(reading, 10.0) == "fresh"
    assert dog.status(reading, 9.9995) == "fresh"  # within future_tolerance_s
    assert dog.status(reading, 9.99) == "stale"


def test_frozen_detector_needs_a_command_a_still_drone_and_a_full_window():
    det = FrozenPoseDetector(SafetyConfig(frozen_window_s=0.5, frozen_command_m=0.05, frozen_epsilon_m=1e-4))
    here = np.array([[1.0, 1.0, 1.0], [2.0, 1.0, 1.0]])
    away = here + [[0.2, 0.0, 0.0], [0.0, 0.0, 0.0]]  # drone 0 commanded 0.2 m away, drone 1 to stay
    found = []
    for k in range(20):
        found.append(det.observe(here, k * DT_S))
        det.sent(away)
    first = next(i for i, f in enumerate(found) if f)
    assert found[first] == [0] and first == 12  # 12 steps of 1/24 s = 0.5 s
    assert det.observe(here, 20 * DT_S) == [0]  # stays frozen, whatever is commanded
    assert det.observe(here + [[1e-3, 0.0, 0.0], [0.0, 0.0, 0.0]], 21 * DT_S) == []  # it moves again
    moving = FrozenPoseDetector(SafetyConfig())
    for k in range(40):  # a drone that follows its setpoint, however slowly, is not frozen
        assert moving.observe(here + [[0.001 * k, 0, 0], [0, 0, 0]], k * DT_S) == []
        moving.sent(away)


def test_safety_layer_stops_on_non_finite_setpoints_and_clock():
    layer = SafetyLayer(Arena(3.0, 2.0, 1.0))
    fresh = SwarmState(np.array([[1.0, 1.0, 1.0]]), np.zeros((1, 3)), 0.0)
    with pytest.raises(SafetyStopError) as info:
        layer.filter(np.array([[np.inf, 1.0, 1.0]]), layer.check(fresh, 0.0))
    assert info.value.reason == "non_finite" and "drone 0" in str(info.value)
    with pytest.raises(SafetyStopError) as info:
        layer.check(fresh, float("nan"))
    assert info.value.reason == "non_finite"


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"ceiling_m": 0.0}, "ceiling_m"),
        ({"ceiling_m": 1.5}, "max_altitude_m"),
        ({"floor_margin_m": 0.3}, "floor_margin_m"),
        ({"stale_bound_s": -1.0}, "stale_bound_s"),
        ({"future_tolerance_s": float("nan")}, "future_tolerance_s"),
        ({"frozen_epsilon_m": 0.1}, "frozen_epsilon_m"),
        ({"frozen_window_s": 0.0}, "frozen_window_s"),
    ],
)
def test_safety_config_rejects_bad_fields_by_name(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        SafetyConfig(**kwargs)


def test_defaults_and_a_mission_above_the_ceiling_is_refused():
    cfg = SafetyConfig()
    assert cfg.ceiling_m == 2.0 and cfg.stale_bound_s == 1.0 and cfg.max_altitude_m <= cfg.ceiling_m
    with pytest.raises(ConfigError, match=r"arena\.altitude_m"):
        SafetyLayer(Arena(3.0, 2.0, 2.5))


# -- signals ---------------------------------------------------------------------------------------------


class SignalledRecorder(CallRecorder):
    """Records calls; at the first ``advance`` a timer thread sends ``signum`` to this process.

    Every ``advance`` takes ``step_sleep_s`` of wall time, like real drones; the ``wait_at``-th one waits (up
    to 5 s) for the signal, so the flight is always still going when it arrives.
    """

    def __init__(self, backend, signum: int, delay_s: float = 0.05, step_sleep_s: float = 0.005) -> None:
        super().__init__(backend)
        self.signum, self.delay_s, self.step_sleep_s = signum, delay_s, step_sleep_s
        self.timer: threading.Timer | None = None
        self.wait_at, self.num_advances = 6, 0

    def advance(self, duration_s: float) -> None:
        self.calls.append("advance")
        self.num_advances += 1
        if self.timer is None:
            self.timer = threading.Timer(self.delay_s, os.kill, (os.getpid(), self.signum))
            self.timer.start()
        deadline = time.monotonic() + (5.0 if self.num_advances == self.wait_at else self.step_sleep_s)
        while time.monotonic() < deadline:
            time.sleep(0.002)  # the signal's handler raises here (or at the next step)
        self.backend.advance(duration_s)


SIGNALS = [s for s in ("SIGTERM", "SIGHUP") if hasattr(signal, s)]


@pytest.fixture
def fallback_handler():
    """Installs a harmless handler per signal for the test (a late signal must not kill the test run)."""
    received: list[int] = []

    def handler(signum, frame):
        received.append(signum)

    previous = {name: signal.signal(getattr(signal, name), handler) for name in SIGNALS}
    yield handler, received
    for name, old in previous.items():
        signal.signal(getattr(signal, name), old)


@pytest.mark.parametrize("name", SIGNALS)
def test_a_signal_during_a_simulated_flight_lands_the_swarm_and_restores_the_handlers(name, fallback_handler):
    handler, received = fallback_handler
    sc = scenario()
    normal = CallRecorder(SimulatedBackend(sc, 3))
    assert fly_on(normal).success
    signum = getattr(signal, name)
    recorder = SignalledRecorder(SimulatedBackend(sc, 3), signum)
    with pytest.raises(FlightSignalInterrupt) as info:
        fly_on(recorder)
    recorder.timer.join()
    assert isinstance(info.value, KeyboardInterrupt) and info.value.signal_name == name
    assert info.value.reason == "signal"
    assert received == []  # the flight's handler took it, not the previous one
    assert signal.getsignal(signum) is handler  # restored after the flight
    calls = recorder.calls
    k = calls.index("land")
    assert calls[:k] == normal.calls[:k] and k < normal.calls.index("land")
    assert calls[k:] == ["land", "exit"]  # nothing sent after the landing


def test_a_signal_while_landing_does_not_stop_the_landing(fallback_handler):
    class SignalsWhileLanding(FakeBackend):
        def land(self):
            os.kill(os.getpid(), signal.SIGTERM)
            super().land()
            self.calls.append("landed")

    backend = SignalsWhileLanding(1)
    with pytest.raises(RuntimeError), safe_flight(backend):  # the original error wins
        raise RuntimeError("radio")
    assert backend.calls == ["enter", "land", "landed", "exit", "close"]
    quiet = SignalsWhileLanding(1)
    with pytest.raises(FlightSignalInterrupt), safe_flight(quiet):  # raised once the backend is closed
        quiet.land()
    assert quiet.calls == ["enter", "land", "landed", "exit", "close"]
    assert fallback_handler[1] == []


def test_safe_flight_off_the_main_thread_keeps_the_handlers(caplog, fallback_handler):
    errors: list[BaseException] = []
    backend = FakeBackend(1)

    def run():
        try:
            with safe_flight(backend):
                assert signal.getsignal(signal.SIGTERM) is fallback_handler[0]
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    with caplog.at_level(logging.DEBUG):
        thread = threading.Thread(target=run)
        thread.start()
        thread.join()
    assert errors == [] and backend.calls == ["enter", "exit", "close"]
