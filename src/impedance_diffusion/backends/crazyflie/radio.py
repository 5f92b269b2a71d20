"""The radio swarm: real Crazyflies through cflib's ``Swarm``, ``SyncCrazyflie`` and commanders (lazy import).

:meth:`RadioSwarm.connect` opens every link in parallel with ``Swarm(uris, factory=...)`` (cflib's
``CachedCfFactory`` unless a factory is injected), waits for the parameters, then on every drone in parallel:
sets the Kalman estimator and the high-level commander, starts the pose source (``stateEstimate.*`` log blocks,
or motion-capture frames forwarded with ``extpos``), resets the estimator and waits for it to converge, and
reads the battery. A lost link is recorded (:meth:`lost_links`) and wakes the backend, which lands the others.

In flight every drone's commands run on its own :class:`~.command_thread.CommandThread`, sent to all drones
at once: a command that raises or does not return within ``send_timeout_s`` marks that drone's link lost
(cflib 0.1.34 can leave a drone's send lock held after a failed send, and every later send to it would wait
forever), so one dead link never holds up the others' setpoints or their landing.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from functools import partial
from typing import Any

import numpy as np

from impedance_diffusion.backends.crazyflie import preflight
from impedance_diffusion.backends.crazyflie.clock import Clock
from impedance_diffusion.backends.crazyflie.command_thread import Command, CommandThread
from impedance_diffusion.backends.crazyflie.mocap import MocapSource, MotionCaptureSource
from impedance_diffusion.backends.crazyflie.swarm_file import DroneEntry, SwarmFile
from impedance_diffusion.errors import BackendError, ImpedanceDiffusionError
from impedance_diffusion.validation import check_positive

logger = logging.getLogger(__name__)

POSE_VARIABLES = (
    "stateEstimate.x",
    "stateEstimate.y",
    "stateEstimate.z",
    "stateEstimate.vx",
    "stateEstimate.vy",
    "stateEstimate.vz",
)
"""The onboard estimate streamed as the pose (6 floats, 24 bytes: one log packet)."""

SEND_TIMEOUT_S = 0.3
"""A command to one drone that has not returned after this many seconds marks its link lost (a send to a
live link returns within milliseconds; seven control periods at 24 Hz)."""


def import_cflib() -> Any:
    """``cflib`` with its link drivers initialised, or a one-line error naming the extra to install."""
    try:
        import cflib.crtp
    except ImportError:
        raise BackendError(
            "the Crazyflie backend needs cflib: pip install 'impedance-diffusion[hardware]'"
        ) from None
    if not cflib.crtp.CLASSES:
        cflib.crtp.init_drivers()
    return cflib


def cflib_version(module: Any) -> str:
    """The installed cflib's version (its distribution metadata: cflib has no ``__version__``)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("cflib")
    except PackageNotFoundError:
        return getattr(module, "__version__", "unknown")


def _cause(exc: BaseException) -> BaseException:
    """The first worker's error behind cflib's "One or more threads raised an exception"."""
    return exc.__cause__ if exc.__cause__ is not None else exc


def _first_line(exc: BaseException) -> str:
    """An error's first line: cflib appends the traceback to its connection errors' text."""
    text = str(exc).strip()
    return text.splitlines()[0].strip() if text else type(exc).__name__


class _Drone:
    """One link's state: the SyncCrazyflie, the latest pose (world frame) and why the link was lost."""

    def __init__(self, index: int, entry: DroneEntry, scf: Any) -> None:
        self.index = index
        self.entry = entry
        self.scf = scf
        self.label = f"drone {index} {entry.name} ({entry.uri})"
        self.lock = threading.Lock()
        self.pos_m = np.full(3, np.nan)
        self.vel_m_s = np.zeros(3)
        self.t_s = -math.inf
        self.lost: str | None = None
        self.commands = CommandThread(f"cf-commands-{index}")
        self.last_extpos: Command | None = None

    @property
    def cf(self) -> Any:
        return self.scf.cf

    @property
    def usable(self) -> bool:
        return self.lost is None and self.scf.cf.link is not None

    def update(self, pos_m: np.ndarray, vel_m_s: np.ndarray | None, t_s: float) -> None:
        with self.lock:
            if vel_m_s is None:  # motion capture: finite difference of positions
                dt = t_s - self.t_s
                ok = math.isfinite(dt) and dt > 1e-4 and np.isfinite(self.pos_m).all()
                vel_m_s = (pos_m - self.pos_m) / dt if ok else np.zeros(3)
            self.pos_m, self.vel_m_s, self.t_s = pos_m, vel_m_s, t_s


class RadioSwarm:
    """Crazyflies over cflib (see the module docstring).

    Args:
        swarm: the swarm file (drones in flight order).
        clock: the backend clock that stamps poses (real time).
        factory: a cflib ``Swarm`` factory (``construct(uri) -> SyncCrazyflie``); ``CachedCfFactory`` when None.
        mocap: the motion-capture source for ``pose_source: mocap``; built from the swarm file when None.
        wake: set when a link is lost, so that the backend stops sleeping.
        send_timeout_s: a command to a drone that takes longer marks its link lost, seconds (> 0).
    """

    def __init__(
        self,
        swarm: SwarmFile,
        clock: Clock,
        factory: Any = None,
        mocap: MocapSource | None = None,
        wake: threading.Event | None = None,
        send_timeout_s: float = SEND_TIMEOUT_S,
    ) -> None:
        self.send_timeout_s = check_positive("RadioSwarm", "send_timeout_s", send_timeout_s)
        self.num_drones = swarm.num_drones
        self._config = swarm
        self._clock = clock
        self._factory = factory
        self._mocap = mocap
        self._wake = wake or threading.Event()
        self._swarm: Any = None
        self._drones: list[_Drone] = []
        self._mocap_thread: threading.Thread | None = None
        self._stop_mocap = threading.Event()

    # --- connection and preflight ------------------------------------------------------------------------

    def connect(self) -> None:
        cflib = import_cflib()
        from cflib.crazyflie.swarm import CachedCfFactory, Swarm

        cfg = self._config
        factory = self._factory or CachedCfFactory(rw_cache=cfg.toc_cache_dir or None)
        self._swarm = Swarm(cfg.uris, factory=factory)
        logger.info("connecting %d Crazyflies (cflib %s)", self.num_drones, cflib_version(cflib))
        try:
            self._swarm.open_links()
        except Exception as exc:  # noqa: BLE001 - cflib raises plain Exceptions
            raise BackendError(f"cannot connect the swarm: {_first_line(_cause(exc))}") from None
        scfs: list[Any] = []
        self._swarm.sequential(scfs.append)
        self._drones = [
            _Drone(i, entry, scf) for i, (entry, scf) in enumerate(zip(cfg.drones, scfs, strict=True))
        ]
        deadline = time.monotonic() + cfg.preflight.connect_timeout_s
        for drone in self._drones:
            while not drone.scf.is_params_updated():
                if time.monotonic() > deadline:
                    raise BackendError(
                        f"{drone.label}: parameters not downloaded within "
                        f"{cfg.preflight.connect_timeout_s:g} s"
                    )
                time.sleep(0.01)
            drone.cf.connection_lost.add_callback(partial(self._on_link_lost, drone))
        if cfg.pose_source == "mocap":
            self._start_mocap()
        self._parallel(self._preflight_one)

    def _parallel(self, func: Any) -> None:
        by_scf = {id(d.scf): d for d in self._drones}
        try:
            self._swarm.parallel_safe(lambda scf: func(by_scf[id(scf)]))
        except Exception as exc:  # noqa: BLE001 - cflib wraps the workers' errors in a plain Exception
            cause = _cause(exc)
            if isinstance(cause, ImpedanceDiffusionError):
                raise cause from None
            raise BackendError(f"preflight failed: {_first_line(cause)}") from None

    def _preflight_one(self, drone: _Drone) -> None:
        cfg, cf = self._config, drone.cf
        for name, value, required in preflight.REQUIRED_PARAMS:
            preflight.ensure_param(cf, name, value, drone.label, required=required)
        if cfg.pose_source == "onboard":
            self._start_pose_log(drone)
        pf = cfg.preflight
        preflight.reset_estimator(
            cf,
            drone.label,
            wake=self._wake,
            threshold=pf.estimator_variance_threshold,
            window=pf.estimator_window,
            period_ms=pf.estimator_period_ms,
            timeout_s=pf.estimator_timeout_s,
        )
        vbat = preflight.read_battery_v(cf, drone.label, pf.min_battery_v)
        logger.info("%s: estimator converged, battery %.2f V", drone.label, vbat)

    def _start_pose_log(self, drone: _Drone) -> None:
        from cflib.crazyflie.log import LogConfig

        config = LogConfig(name="pose", period_in_ms=self._config.pose_log_period_ms)
        for variable in POSE_VARIABLES:
            config.add_variable(variable, "float")

        def received(timestamp: int, data: dict[str, float], block: Any) -> None:
            values = np.array([data[v] for v in POSE_VARIABLES], float)
            drone.update(values[:3], values[3:], self._clock.now_s())

        config.data_received_cb.add_callback(received)
        try:
            drone.cf.log.add_config(config)
        except (KeyError, AttributeError) as exc:
            raise preflight.PreflightError(f"{drone.label}: pose log block refused: {exc}") from None
        config.start()

    def _start_mocap(self) -> None:
        if self._mocap is None:
            self._mocap = MotionCaptureSource(self._config.mocap)
        self._mocap_thread = threading.Thread(target=self._forward_mocap, name="mocap-extpos", daemon=True)
        self._mocap_thread.start()

    def _forward_mocap(self) -> None:
        """Each frame: every drone's rigid body -> its pose here and ``extpos`` to the drone."""
        while not self._stop_mocap.is_set():
            frame = self._mocap.next_frame(0.1)
            if not frame:
                continue
            t = self._clock.now_s()
            for drone in self._drones:
                position = frame.get(drone.entry.rigid_body)
                if position is None or not drone.usable:
                    continue
                drone.update(np.asarray(position, float), None, t)
                self._forward_extpos(drone, tuple(float(v) for v in position))

    def _forward_extpos(self, drone: _Drone, position: tuple[float, ...]) -> None:
        """``extpos`` on the drone's command thread; a frame is dropped while the previous one is being sent."""
        last = drone.last_extpos
        if last is not None and not last.done:
            if time.monotonic() - last.submitted_s > self.send_timeout_s:
                self._lose(drone, f"extpos did not return within {self.send_timeout_s:g} s")
            return
        if last is not None and last.error is not None:
            self._lose(drone, f"extpos failed: {_first_line(last.error)}")
            return
        drone.last_extpos = drone.commands.submit(partial(drone.cf.extpos.send_extpos, *position))

    def _on_link_lost(self, drone: _Drone, uri: str, message: str) -> None:
        text = str(message).strip()
        self._lose(drone, text.splitlines()[0].strip() if text else "link lost")

    def _lose(self, drone: _Drone, why: str) -> None:
        """Record ``drone``'s link as lost (the first reason stays) and wake the backend."""
        if drone.lost is None:
            drone.lost = why
            logger.error("%s: link lost (%s)", drone.label, why)
        self._wake.set()

    # --- state ---------------------------------------------------------------------------------------------

    def poses(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        pos = np.zeros((self.num_drones, 3))
        vel = np.zeros((self.num_drones, 3))
        t = np.zeros(self.num_drones)
        for drone in self._drones:
            with drone.lock:
                pos[drone.index], vel[drone.index], t[drone.index] = drone.pos_m, drone.vel_m_s, drone.t_s
        return pos, vel, t

    def lost_links(self) -> dict[int, str]:
        return {d.index: d.lost for d in self._drones if d.lost is not None}

    # --- commands (skipping lost links) --------------------------------------------------------------------

    def _each(self, send: Any) -> None:
        """``send(drone)`` for every usable drone, all at once on their command threads, waiting at most
        ``send_timeout_s`` in all: a drone whose command raised or is still running is marked lost."""
        sent = [(d, d.commands.submit(partial(send, d))) for d in self._drones if d.usable]
        deadline = time.monotonic() + self.send_timeout_s
        for drone, command in sent:
            if not command.wait_s(deadline - time.monotonic()):
                self._lose(drone, f"a command did not return within {self.send_timeout_s:g} s")
            elif command.error is not None:
                self._lose(drone, f"a command failed: {_first_line(command.error)}")

    def arm(self) -> None:
        self._each(lambda d: d.cf.supervisor.send_arming_request(True))

    def takeoff(self, heights_m: np.ndarray, yaw_rad: float, duration_s: float) -> None:
        self._each(
            lambda d: d.cf.high_level_commander.takeoff(float(heights_m[d.index]), duration_s, yaw=yaw_rad)
        )

    def go_to(self, targets_m: np.ndarray, yaw_rad: float, duration_s: float) -> None:
        def send(d: _Drone) -> None:
            x, y, z = (float(v) for v in targets_m[d.index])
            d.cf.high_level_commander.go_to(x, y, z, yaw_rad, duration_s)

        self._each(send)

    def send_positions(self, targets_m: np.ndarray, yaw_rad: float) -> None:
        yaw_deg = math.degrees(yaw_rad)

        def send(d: _Drone) -> None:
            x, y, z = (float(v) for v in targets_m[d.index])
            d.cf.commander.send_position_setpoint(x, y, z, yaw_deg)

        self._each(send)

    def send_full_state(
        self, targets_m: np.ndarray, velocity_m_s: np.ndarray, accel_m_s2: np.ndarray, yaw_rad: float
    ) -> None:
        half = yaw_rad / 2.0
        orientation = (0.0, 0.0, math.sin(half), math.cos(half))  # qx, qy, qz, qw

        def send(d: _Drone) -> None:
            i = d.index
            pos, vel, acc = ([float(v) for v in a[i]] for a in (targets_m, velocity_m_s, accel_m_s2))
            d.cf.commander.send_full_state_setpoint(pos, vel, acc, orientation, 0.0, 0.0, 0.0)

        self._each(send)

    def notify_setpoint_stop(self) -> None:
        self._each(lambda d: d.cf.commander.send_notify_setpoint_stop())

    def land(self, heights_m: np.ndarray, yaw_rad: float, duration_s: float) -> None:
        self._each(
            lambda d: d.cf.high_level_commander.land(float(heights_m[d.index]), duration_s, yaw=yaw_rad)
        )

    def stop_motors(self) -> None:
        def send(d: _Drone) -> None:
            d.cf.high_level_commander.stop()
            d.cf.supervisor.send_arming_request(False)

        self._each(send)

    def close(self) -> None:
        self._stop_mocap.set()
        if self._mocap_thread is not None:
            self._mocap_thread.join(timeout=1.0)
        if self._mocap is not None:
            self._mocap.close()
        for drone in self._drones:
            drone.commands.stop()
        if self._swarm is None:
            return
        threads = [threading.Thread(target=_close_quietly, args=(d,), daemon=True) for d in self._drones]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(timeout=5.0)
        if not self._drones:  # connection failed half way: let cflib close what it opened
            self._swarm.close_links()
        self._swarm = None


def _close_quietly(drone: _Drone) -> None:
    try:
        drone.scf.close_link()
    except Exception:  # noqa: BLE001 - closing is best effort
        logger.exception("%s: closing the link failed", drone.label)
