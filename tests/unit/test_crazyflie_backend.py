"""The Crazyflie backend, through cflib's real ``Crazyflie``/``SyncCrazyflie``/``Swarm``/commanders.

The radio is replaced by :class:`~tests.unit.crazyflie_firmware.FakeCrazyflie`: a software-in-the-loop drone
on a UDP port of 127.0.0.1 that cflib's own UDP link driver connects to (``udp://`` URIs in the swarm file).
The tests decode the CRTP packets each fake drone received and compare whole command sequences with a normal
flight's. The dry run (no radio) passes the shared Backend suite on a virtual clock.
"""

from __future__ import annotations

import importlib.metadata
import logging
import os
import signal
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("cflib", reason="the Crazyflie backend's tests need cflib (the test extra)")

from impedance_diffusion.backends.base import FlightSignalInterrupt, safe_flight  # noqa: E402
from impedance_diffusion.backends.crazyflie import (  # noqa: E402
    CrazyflieBackend,
    LinkLostError,
    PreflightError,
    VirtualClock,
    load_swarm_file,
    parse_swarm_file,
)
from impedance_diffusion.backends.crazyflie.setpoint_log import read_setpoints_csv  # noqa: E402
from impedance_diffusion.backends.crazyflie.swarm_file import FrameTransform  # noqa: E402
from impedance_diffusion.control.controller import ControllerConfig  # noqa: E402
from impedance_diffusion.control.shaping import ShapingConfig  # noqa: E402
from impedance_diffusion.errors import BackendError, ConfigError  # noqa: E402
from impedance_diffusion.flight.loop import FlightConfig, fly  # noqa: E402
from impedance_diffusion.retrieval.parameters import ImpedanceParameters, LinkImpedance, ParameterTable  # noqa: E402
from impedance_diffusion.world.scenario import Arena, Scenario, SwarmSettings  # noqa: E402

from . import test_backend_conformance as conformance  # noqa: E402
from .crazyflie_firmware import LOG_VARIABLES, SETPOINTS, FakeCrazyflie, decode, kinds  # noqa: E402

EXAMPLE = Path(__file__).resolve().parents[2] / "src/impedance_diffusion/data_files/swarm_example.yaml"
DT_S = 1 / 24
FRAME = {"translation_m": [-1.75, -1.75, 0.0], "yaw_rad": 0.0}
TRANSFORM = FrameTransform(**{k: tuple(v) if isinstance(v, list) else v for k, v in FRAME.items()})
FAST = {  # short moves and fast preflight so that a flight over the fake link takes a few seconds
    "takeoff_duration_s": 0.3,
    "land_duration_s": 0.4,
    "move_speed_m_s": 2.0,
    "pose_log_period_ms": 10,
    "preflight": {"estimator_period_ms": 10, "estimator_timeout_s": 5.0},
}
SHUTDOWN = ["hl_stop", "disarm", "rpyt"]  # after touch-down: motors off, disarm, cflib's link close


def swarm_for(xy: np.ndarray, uris: list[str] | None = None, **extra):
    drones = [
        {
            "name": f"cf{i}",
            "uri": (uris[i] if uris else f"radio://0/80/2M/E7E7E7E70{i}"),
            "initial_position_m": list(p),
        }
        for i, p in enumerate(np.asarray(xy, float)[:, :2])
    ]
    return parse_swarm_file({"drones": drones, "frame": FRAME, **FAST, **extra}, "test-swarm.yaml")


class FakeSwarm:
    """Fake drones standing at arena positions ``xy`` and the swarm file that names them."""

    def __init__(self, xy, **fake_kw) -> None:
        xy = np.asarray(xy, float)
        floor = np.column_stack([xy[:, :2], np.zeros(len(xy))])
        self.fakes = [FakeCrazyflie(p, **fake_kw) for p in TRANSFORM.to_world(floor)]
        self.file = swarm_for(xy, [f.uri for f in self.fakes])

    def backend(self, **kw) -> CrazyflieBackend:
        return CrazyflieBackend(self.file, **kw)

    def commands(self, i: int):
        return decode(self.fakes[i].received)

    def close(self) -> None:
        for fake in self.fakes:
            fake.kill()


@pytest.fixture
def fake_swarm():
    made: list[FakeSwarm] = []

    def make(xy, **kw) -> FakeSwarm:
        made.append(FakeSwarm(xy, **kw))
        return made[-1]

    yield make
    for swarm in made:
        swarm.close()


# --- swarm file ---------------------------------------------------------------------------------------------


def test_the_example_swarm_file_loads_with_the_leader_first(tmp_path):
    swarm = load_swarm_file(EXAMPLE)
    assert [d.name for d in swarm.drones] == ["cf1", "cf2", "cf3"] and swarm.pose_source == "onboard"
    text = EXAMPLE.read_text().replace("leader: cf1", "leader: cf3")
    (tmp_path / "swarm.yaml").write_text(text)
    assert [d.name for d in load_swarm_file(tmp_path / "swarm.yaml").drones] == ["cf3", "cf1", "cf2"]


@pytest.mark.parametrize(
    ("patch", "field", "value"),
    [
        ({"colour": 1}, "colour", "1"),
        ({"leader": "cf9"}, "leader", "'cf9'"),
        ({"pose_source": "mocap"}, "mocap", "None"),
        ({"pose_source": "gps"}, "pose_source", "'gps'"),
        ({"pose_log_period_ms": 15}, "pose_log_period_ms", "15"),
        ({"flight_altitude_m": "high"}, "flight_altitude_m", "'high'"),
        ({"frame": {"translation_m": [0, 0]}}, "translation_m", "(0, 0)"),
        ({"preflight": {"min_battery_v": 9}}, "min_battery_v", "9"),
        ({"mocap": {"system": "sonar", "hostname": "h"}}, "system", "'sonar'"),
    ],
)
def test_swarm_file_errors_name_the_file_the_field_and_the_value(tmp_path, patch, field, value):
    import yaml

    data = yaml.safe_load(EXAMPLE.read_text())
    data.update(patch)
    path = tmp_path / "swarm.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as info:
        load_swarm_file(path)
    message = str(info.value)
    assert message.startswith(str(path)) and field in message and value in message and "\n" not in message


@pytest.mark.parametrize(
    ("drones", "field"),
    [
        ([{"name": "a", "uri": "radio://0/80/2M/1", "initial_position_m": [0, 0]}] * 2, "drones[1].name"),
        ([{"name": "a", "uri": "bluetooth://x", "initial_position_m": [0, 0]}], "uri"),
        ([{"name": "a", "uri": "radio://0/80/2M/1", "initial_position_m": [0, 0, 0]}], "initial_position_m"),
        ([], "drones"),
    ],
)
def test_swarm_file_drone_errors(drones, field):
    with pytest.raises(ConfigError, match=rf"^swarm\.yaml: .*{field.replace('[', '.').replace(']', '.')}"):
        parse_swarm_file({"drones": drones}, "swarm.yaml")


def test_the_frame_transform_round_trips_and_rotates():
    frame = FrameTransform((1.0, -2.0, 0.5), np.pi / 2)
    arena = np.array([[1.0, 0.0, 1.0], [0.0, 2.0, 0.0]])
    world = frame.to_world(arena)
    np.testing.assert_allclose(world, [[1.0, -1.0, 1.5], [-1.0, -2.0, 0.5]], atol=1e-12)
    np.testing.assert_allclose(frame.to_arena(world), arena, atol=1e-12)


# --- the shared Backend suite: dry run (virtual clock) and, where it applies, the fake link ----------------

NOT_ON_THE_LINK = {
    # float32 log variables cannot meet its 1e-9 tolerance
    "test_reset_places_drones_where_asked_and_rejects_bad_shapes": "float32 poses",
    # real time: the 10 ms log period cannot meet its 1/240 s stamp tolerance
    "test_read_poses_shapes_finite_and_time_stamps_increase": "real-time stamps",
    # real time: 3 s of flight each, covered by the flight tests below
    "test_setpoints_then_advance_move_drones_toward_them": "covered below",
    "test_obstacle_positions_are_none_or_one_centre_per_obstacle": "no obstacle tracking",
    "test_fly_reaches_the_goal_on_every_backend": "20 s of real time",
    # covered packet by packet by test_an_exception_lands_where_a_normal_flight_would_go_on and the SIGTERM test
    "test_safe_flight_lands_on_an_error_where_a_normal_flight_would_go_on": "covered below",
    # real time: 3 s of flight; the flight tests below check that nothing but the shutdown follows a landing
    "test_after_land_nothing_moves_up": "covered below",
}


@pytest.fixture(params=["dry-run", "link"])
def make_backend(request, fake_swarm):
    """The conformance suite's factory ``(num_drones, scenario) -> backend``."""
    if request.param == "link" and request.node.originalname in NOT_ON_THE_LINK:
        pytest.skip(f"not on the real-time fake link: {NOT_ON_THE_LINK[request.node.originalname]}")

    def make(num_drones: int = 3, sc=None):
        start = np.vstack([conformance.START_M, [[2.0, 2.0, 1.0]]])[:num_drones]
        if request.param == "dry-run":
            return CrazyflieBackend(swarm_for(start), dry_run=True, clock=VirtualClock())
        return fake_swarm(start).backend()

    return make


for _name in [n for n in dir(conformance) if n.startswith("test_")]:
    globals()[_name] = getattr(conformance, _name)


# --- flights over the fake link -----------------------------------------------------------------------------

START = np.array([[1.0, 1.0, 1.0], [1.5, 1.0, 1.0]])  # arena frame


def scripted(backend: CrazyflieBackend, steps: int, fail_at: int | None = None) -> list[np.ndarray]:
    """Reset, ``steps`` read/send/advance steps moving +x, land (as the flight loop); raise at ``fail_at``."""
    sent = []
    with safe_flight(backend):
        backend.reset(START)
        for step in range(steps):
            backend.read_poses()
            if step == fail_at:
                raise RuntimeError("controller failed")
            target = START + [0.02 * (step + 1), 0.0, 0.0]
            backend.send_setpoints(target)
            sent.append(TRANSFORM.to_world(target))
            backend.advance(DT_S)
        backend.land()
    return sent


def after(commands, kind: str):
    index = [c.kind for c in commands].index(kind)
    return commands[index], commands[index + 1 :]


def test_a_normal_flight_sends_preflight_takeoff_setpoints_at_24_hz_then_lands(fake_swarm, tmp_path):
    swarm = fake_swarm(START)
    sent = scripted(swarm.backend(setpoints_csv=tmp_path / "setpoints.csv"), 24)
    for i, fake in enumerate(swarm.fakes):
        commands = swarm.commands(i)
        assert kinds(commands) == [
            "param",  # stabilizer.estimator = 2 (Kalman)
            "param",  # commander.enHighLevel = 1
            "param",  # kalman.resetEstimation = 1
            "param",  # kalman.resetEstimation = 0
            "arm",
            "takeoff",
            "go_to",
            "position*",
            "notify_setpoint_stop",
            "land",
            *SHUTDOWN,
        ]
        params = [c.values for c in commands if c.kind == "param"]
        assert params == [("stabilizer.estimator", 2), ("commander.enHighLevel", 1),
                          ("kalman.resetEstimation", 1), ("kalman.resetEstimation", 0)]  # fmt: skip
        takeoff, _ = after(commands, "takeoff")
        # the estimator was waited for: take-off only after the variances had settled
        assert fake.variance_settled_s is not None and takeoff.t_s > fake.variance_settled_s
        assert takeoff.values == pytest.approx((1.0, 0.3))
        positions = [c for c in commands if c.kind == "position"]
        np.testing.assert_allclose([c.values[:3] for c in positions], [s[i] for s in sent], atol=1e-5)
        assert all(c.values[3] == 0.0 for c in positions)  # yaw, degrees
        stamps = np.array([c.t_s for c in positions])
        gaps = np.diff(stamps)
        assert np.median(gaps) == pytest.approx(DT_S, abs=0.003)
        # deadlines 1/24 s apart: no drift (median over 12-step spans, robust to one late wake-up)
        assert np.median(stamps[12:] - stamps[:-12]) / 12 == pytest.approx(DT_S, abs=0.001)
        assert gaps.max() < 2.5 * DT_S  # no stall (loose: the test machine's cores are shared)
        land, rest = after(commands, "land")
        assert land.values == pytest.approx((0.0, 0.4))  # to the floor (world z of the arena floor)
        assert [c.kind for c in rest] == SHUTDOWN  # nothing but the shutdown after the landing command
        assert rest[0].t_s - land.t_s >= 0.4  # ... and only once it has touched down
        assert rest[-1].values == (0.0, 0.0, 0.0, 0)  # cflib's zero-thrust setpoint as the link closes
    table = read_setpoints_csv(tmp_path / "setpoints.csv")
    np.testing.assert_allclose(table[:, 2:5], np.vstack(sent), atol=1e-6)  # the stream, drone by drone
    np.testing.assert_array_equal(table[:, 1], np.tile([0, 1], 24))


def test_the_dry_run_writes_the_stream_the_radio_carries(fake_swarm, tmp_path):
    swarm = fake_swarm(START)
    scripted(swarm.backend(setpoints_csv=tmp_path / "radio.csv"), 12)
    dry = CrazyflieBackend(swarm.file, dry_run=True, setpoints_csv=tmp_path / "setpoints.csv")
    scripted(dry, 12)
    radio, dry_table = (
        read_setpoints_csv(tmp_path / "radio.csv"),
        read_setpoints_csv(tmp_path / "setpoints.csv"),
    )
    np.testing.assert_allclose(dry_table[:, 1:], radio[:, 1:], atol=1e-9)
    on_air = np.array([c.values[:3] for c in swarm.commands(1) if c.kind == "position"])
    np.testing.assert_allclose(dry_table[dry_table[:, 1] == 1, 2:5], on_air, atol=1e-5)
    stamps = dry_table[::2, 0]  # the dry run keeps real time too
    assert np.median(stamps[6:] - stamps[:-6]) / 6 == pytest.approx(DT_S, abs=0.001)
    assert [k for _, k in dry.link.commands if k != "position"] == [
        "connect", "arm", "takeoff", "go_to", "notify_setpoint_stop", "land", "stop", "close",
    ]  # fmt: skip


def test_a_low_battery_refuses_to_arm(fake_swarm):
    swarm = fake_swarm(START)
    swarm.fakes[1].vbat_v = 3.5
    with pytest.raises(PreflightError, match=r"drone 1 .*3\.50 V, below 3\.80 V"):
        scripted(swarm.backend(), 5)
    for i in range(2):
        sent = {c.kind for c in swarm.commands(i)}
        assert not sent & {"arm", "takeoff", "go_to", "position", "land"}


def test_a_refused_preflight_announces_no_landing_and_leaves_no_setpoints_csv(fake_swarm, tmp_path, caplog):
    swarm = fake_swarm(START)
    swarm.fakes[1].vbat_v = 3.5
    stale = tmp_path / "setpoints.csv"  # an earlier flight's, in the same output folder
    stale.write_text("t_s,drone,x_m,y_m,z_m,yaw_rad\n0.0,0,1.0,1.0,1.0,0.0\n")
    backend = swarm.backend(setpoints_csv=stale)
    with caplog.at_level(logging.DEBUG, logger="impedance_diffusion"), pytest.raises(PreflightError):
        scripted(backend, 5)
    assert not backend.airborne
    assert "landing" not in caplog.text.lower()
    assert not stale.exists()  # no header-only file, and no stale stream mistaken for this flight's


def test_the_connect_line_names_the_installed_cflib_version(fake_swarm, caplog):
    installed = importlib.metadata.version("cflib")
    with caplog.at_level(logging.INFO, logger="impedance_diffusion"):
        scripted(fake_swarm(START).backend(), 2)
    assert f"(cflib {installed})" in caplog.text


def test_an_exception_lands_where_a_normal_flight_would_go_on(fake_swarm):
    normal, failing = fake_swarm(START), fake_swarm(START)
    scripted(normal.backend(), 5)
    with pytest.raises(RuntimeError, match="controller failed"):
        scripted(failing.backend(), 5, fail_at=2)
    normal_kinds = [c.kind for c in normal.commands(0)]
    failing_kinds = [c.kind for c in failing.commands(0)]
    prefix = normal_kinds[: normal_kinds.index("position") + 2]  # up to the second setpoint
    assert failing_kinds == prefix + ["notify_setpoint_stop", "land", *SHUTDOWN]
    assert normal_kinds.count("position") == 5


def test_sigterm_during_a_flight_lands_and_restores_the_handler(fake_swarm):
    swarm = fake_swarm(START)
    backend = swarm.backend()
    previous = signal.getsignal(signal.SIGTERM)
    sent_at: list[float] = []

    def flight():
        with safe_flight(backend):
            backend.reset(START)
            threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGTERM)).start()
            sent_at.append(time.monotonic())
            for _ in range(240):  # 10 s unless interrupted
                backend.read_poses()
                backend.send_setpoints(START)
                backend.advance(DT_S)

    with pytest.raises(FlightSignalInterrupt, match="SIGTERM"):
        flight()
    assert signal.getsignal(signal.SIGTERM) is previous
    for i in range(2):
        commands = swarm.commands(i)
        land, rest = after(commands, "land")
        assert [c.kind for c in rest] == SHUTDOWN
        positions = [c for c in commands if c.kind == "position"]
        assert 4 <= len(positions) <= 12  # about 0.3 s of setpoints, not 10 s
        assert land.t_s - positions[-1].t_s < 2 * DT_S  # landed within a control period


PARAMETERS = ParameterTable(
    {"cylinder": ImpedanceParameters(LinkImpedance(1, 7, 3), LinkImpedance(1, 9, 5), 0.5, 0.65, 0.3)}
)


def _scenario(followers: int) -> Scenario:
    return Scenario("hardware", Arena(3.5, 3.5, 1.0), (), (0.7, 1.75), (2.8, 1.75), SwarmSettings(followers))


def _fly_on(swarm: FakeSwarm, event, at_s: float, max_time_s: float = 4.0, controller=None, **backend_kw):
    """fly() on the fake link (``backend_kw`` to the backend), calling ``event()`` ``at_s`` after the first
    setpoint."""
    sc = _scenario(len(swarm.fakes) - 1)
    fired = threading.Event()

    def watch():
        while not any(c.kind in SETPOINTS for c in swarm.commands(0)):
            time.sleep(0.01)
        time.sleep(at_s)
        event()
        fired.set()

    threading.Thread(target=watch, daemon=True).start()
    config = FlightConfig(write_plots=False, write_animation=False, max_time_s=max_time_s)
    if controller is not None:
        config = replace(config, controller=controller)
    result = fly(sc, np.array([sc.start_m, sc.goal_m]), PARAMETERS, config, backend=swarm.backend(**backend_kw))
    assert fired.is_set()
    return result


def _flight_start_xy(followers: int) -> np.ndarray:
    sc = _scenario(followers)
    dry = CrazyflieBackend(swarm_for(np.zeros((followers + 1, 2))), dry_run=True, clock=VirtualClock())
    config = FlightConfig(write_plots=False, write_animation=False, max_time_s=0.1)
    return fly(sc, np.array([sc.start_m, sc.goal_m]), PARAMETERS, config, backend=dry).log.pos_m[0, :, :2]


def _landed_after_the_last_setpoint(swarm: FakeSwarm, i: int) -> None:
    commands = swarm.commands(i)
    land, rest = after(commands, "land")
    assert [c.kind for c in rest] == SHUTDOWN
    assert any(c.kind in SETPOINTS for c in commands)
    assert commands[commands.index(land) - 1].kind == "notify_setpoint_stop"


def test_a_geofence_breach_lands_the_swarm(fake_swarm):
    swarm = fake_swarm(_flight_start_xy(1))

    def push_out():
        swarm.fakes[1].offset_m = np.array([-3.0, 0.0, 0.0])  # 1.3 m outside the arena

    result = _fly_on(swarm, push_out, 0.4)
    assert result.failure_reason == "geofence" and not result.success
    for i in range(2):
        _landed_after_the_last_setpoint(swarm, i)


def test_a_stale_pose_holds_then_lands(fake_swarm):
    swarm = fake_swarm(_flight_start_xy(1))

    def go_silent():
        swarm.fakes[1].frozen = True

    result = _fly_on(swarm, go_silent, 0.3)
    assert result.failure_reason == "stale_poses"
    stale = result.log.stale
    assert stale.any() and not stale[0]
    # while stale, every drone holds its last fresh position
    first = int(np.flatnonzero(stale)[0])
    np.testing.assert_allclose(
        result.log.setpoints_m[first:],
        np.broadcast_to(result.log.setpoints_m[first], result.log.setpoints_m[first:].shape),
        atol=1e-12,
    )
    for i in range(2):
        _landed_after_the_last_setpoint(swarm, i)


def test_one_lost_link_lands_the_whole_swarm(fake_swarm):
    swarm = fake_swarm(_flight_start_xy(2))
    lost_at: list[float] = []

    def vanish():
        lost_at.append(time.monotonic())
        swarm.fakes[1].kill()

    with pytest.raises(LinkLostError, match=r"drone 1 \(udp://"):
        _fly_on(swarm, vanish, 0.4)
    for i in (0, 2):
        commands = swarm.commands(i)
        _landed_after_the_last_setpoint(swarm, i)
        assert after(commands, "land")[0].t_s - lost_at[0] < 0.5
    assert not {"land", "notify_setpoint_stop"} & {c.kind for c in swarm.commands(1)}


class RecordingFactory:
    """cflib's ``CachedCfFactory``, keeping every ``SyncCrazyflie`` it builds (by URI)."""

    def __init__(self) -> None:
        from cflib.crazyflie.swarm import CachedCfFactory

        self._factory = CachedCfFactory()
        self.made: dict[str, object] = {}

    def construct(self, uri: str):
        self.made[uri] = self._factory.construct(uri)
        return self.made[uri]


def _fly_within(swarm: FakeSwarm, event, at_s: float, factory, limit_s: float = 30.0):
    """``_fly_on`` with ``factory`` on a thread: its outcome (result or error), failing if it is not done
    within ``limit_s`` (a hung flight fails the test instead of hanging it)."""
    outcome: list[object] = []

    def run():
        try:
            outcome.append(_fly_on(swarm, event, at_s, factory=factory))
        except Exception as exc:  # noqa: BLE001 - handed to the test
            outcome.append(exc)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(limit_s)
    assert not thread.is_alive(), f"the flight hung for more than {limit_s:g} s"
    return outcome[0]


@pytest.mark.parametrize("leaked_by", ["our_send", "earlier_send"])
def test_a_leaked_cflib_send_lock_marks_one_drone_lost_and_the_others_land(fake_swarm, leaked_by):
    """cflib 0.1.34's ``Crazyflie.send_packet`` never releases ``_send_lock`` when the link's send raises: our
    command raising, or a later command of that drone blocked on the leaked lock, loses that drone only."""
    from cflib.crtp.crtpstack import CRTPPacket, CRTPPort

    swarm = fake_swarm(_flight_start_xy(2))
    factory = RecordingFactory()
    leaked_at: list[float] = []

    def leak():
        cf = factory.made[swarm.fakes[1].uri].cf
        link, healthy = cf.link, cf.link.send_packet

        def fails(packet):
            if leaked_by == "our_send" and packet.port == CRTPPort.LINKCTRL:
                return healthy(packet)  # cflib's 10 Hz ping goes through: our command is the send that fails
            raise OSError("radio queue full")

        link.send_packet = fails
        if leaked_by == "earlier_send":  # a send from another thread leaks the lock; the link then works again
            with pytest.raises(OSError):
                cf.send_packet(CRTPPacket(0xFF))
            link.send_packet = healthy
        leaked_at.append(time.monotonic())

    error = _fly_within(swarm, leak, 0.4, factory)
    assert isinstance(error, LinkLostError), error
    reason = "a command failed: radio queue full" if leaked_by == "our_send" else "did not return within 0.3 s"
    assert "drone 1 (udp://" in str(error) and reason in str(error)
    cf = factory.made[swarm.fakes[1].uri].cf
    assert not cf._send_lock.acquire(timeout=0.05)  # the lock is leaked: cflib's own sends to drone 1 hang
    for i in (0, 2):
        _landed_after_the_last_setpoint(swarm, i)
        assert after(swarm.commands(i), "land")[0].t_s - leaked_at[0] < 1.0
    assert not {"land", "notify_setpoint_stop"} & {c.kind for c in swarm.commands(1)}


def test_motion_capture_poses_are_forwarded_with_extpos(fake_swarm):
    swarm = fake_swarm(START)
    world = [fake.estimate(0.0)[0] for fake in swarm.fakes]

    class Mocap:
        """Two rigid bodies standing still, one frame every 10 ms."""

        closed = False

        def next_frame(self, timeout_s):
            time.sleep(0.01)
            return {f"cf{i}": tuple(p + [0.0, 0.0, 0.01]) for i, p in enumerate(world)}

        def close(self):
            self.closed = True

    uris = [fake.uri for fake in swarm.fakes]
    file = swarm_for(START, uris, pose_source="mocap", mocap={"system": "vicon", "hostname": "mocap.local"})
    mocap = Mocap()
    backend = CrazyflieBackend(file, mocap=mocap)
    with safe_flight(backend):
        backend.reset(START)
        reading = backend.read_poses()
        backend.land()
    assert mocap.closed
    np.testing.assert_allclose(reading.pos_m[:, :2], START[:, :2], atol=1e-6)  # the mocap's position
    np.testing.assert_allclose(reading.pos_m[:, 2], 0.01, atol=1e-6)
    for i, fake in enumerate(swarm.fakes):
        assert len(fake.extpos) > 20
        np.testing.assert_allclose(fake.extpos[-1][1:], world[i] + [0.0, 0.0, 0.01], atol=1e-6)
        blocks = [p.data[2:] for p in fake.received if p.port == 5 and p.channel == 1 and p.data[0] == 6]
        logged = {LOG_VARIABLES[b[k + 1] | b[k + 2] << 8] for b in blocks for k in range(0, len(b), 3)}
        assert logged == {"kalman.varPX", "kalman.varPY", "kalman.varPZ", "pm.vbat"}  # no stateEstimate


def test_a_closed_backend_refuses_and_setpoints_need_a_takeoff():
    backend = CrazyflieBackend(swarm_for(START), dry_run=True, clock=VirtualClock())
    with pytest.raises(BackendError, match="reset"):
        backend.send_setpoints(START)
    backend.reset(START)
    backend.land()
    with pytest.raises(BackendError, match="landed"):
        backend.send_setpoints(START)
    backend.close()
    with pytest.raises(BackendError, match="closed"):
        backend.reset(START)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--dry-run"], "--swarm and --dry-run need --backend crazyflie"),
        (["--backend", "crazyflie"], "--backend crazyflie needs --swarm"),
        (
            ["--backend", "crazyflie", "--swarm", str(EXAMPLE), "--followers", "1"],
            "3 drones, the scenario flies 2",
        ),
    ],
)
def test_fly_options_are_checked_before_anything_flies(tmp_path, capsys, options, message):
    from impedance_diffusion.cli.main import main

    scenario = Path(__file__).resolve().parents[2] / "scenarios/paper/e1_a.yaml"
    code = main(["fly", str(scenario), "--planner", "astar", "--out", str(tmp_path / "out"), *options])
    assert code == 2 and message in capsys.readouterr().err


def test_a_flight_sends_the_shaped_stream_as_full_state_setpoints(fake_swarm):
    """With the feed-forward on, over cflib's own commander: every in-flight setpoint is a full-state one whose
    velocity and acceleration are within the shaping limits, and whose positions step by at most
    v_max dt + a_max dt^2 / 2."""
    swarm = fake_swarm(_flight_start_xy(1))
    shaped = ControllerConfig(shaping=ShapingConfig(enabled=True, feed_forward=True))
    result = _fly_on(swarm, lambda: None, 0.0, max_time_s=2.0, controller=shaped)
    limits = shaped.shaping
    bound_m = limits.max_step_m(DT_S)
    for i in range(2):
        commands = swarm.commands(i)
        assert not [c for c in commands if c.kind == "position"]
        full = [c.values for c in commands if c.kind == "full_state"]
        assert len(full) == len(result.log.t_s)
        pos, vel, acc = (np.array([v[k : k + 3] for v in full]) for k in (0, 3, 6))
        np.testing.assert_allclose(TRANSFORM.to_arena(pos), result.log.setpoints_m[:, i], atol=1e-3)  # mm
        assert np.linalg.norm(vel, axis=1).max() <= limits.max_speed_m_s + 2e-3
        assert np.linalg.norm(acc, axis=1).max() <= limits.max_accel_m_s2 + 2e-3
        assert np.linalg.norm(vel, axis=1).max() > 0.1  # the feed-forward is carried, not zeros
        assert np.linalg.norm(np.diff(pos, axis=0), axis=1).max() <= bound_m + 2e-3


def test_by_default_the_shaped_stream_goes_out_as_position_setpoints(fake_swarm):
    """The shaped setpoints already lead each drone by its tracking lag (DroneModel): no feed-forward on top."""
    swarm = fake_swarm(_flight_start_xy(1))
    shaped = ControllerConfig(shaping=ShapingConfig(enabled=True))
    result = _fly_on(swarm, lambda: None, 0.0, max_time_s=2.0, controller=shaped)
    bound_m = shaped.shaping.max_step_m(DT_S)
    for i in range(2):
        commands = swarm.commands(i)
        assert not [c for c in commands if c.kind == "full_state"]
        pos = np.array([c.values[:3] for c in commands if c.kind == "position"])
        assert len(pos) >= len(result.log.t_s)
        assert np.linalg.norm(np.diff(result.log.setpoints_m[:, i], axis=0), axis=1).max() <= bound_m + 1e-9
