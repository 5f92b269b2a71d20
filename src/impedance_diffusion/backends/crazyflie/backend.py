"""``CrazyflieBackend``: the :class:`~impedance_diffusion.backends.base.Backend` of a Crazyflie 2.1 swarm.

Lifecycle, as the flight loop drives it:

* ``reset(initial_positions_m)``: the first call connects (cflib ``Swarm``), runs the preflight checks
  (parameters, estimator convergence, battery, each drone near its ``initial_position_m``), installs the
  signal handlers, arms, takes off with the high-level commander to ``flight_altitude_m`` and flies to the
  requested positions (high-level ``go_to``); a later call while flying hands control back to the high-level
  commander and flies there again;
* ``send_setpoints``: one low-level setpoint per drone (world frame), recorded in ``setpoints.csv``: cflib's
  full-state setpoint (position, velocity and acceleration feed-forward) when the controller sends the shaped
  feed-forward, else a position setpoint;
* ``read_poses``: the latest poses in the arena frame, stamped with the *oldest* drone's measurement time, so
  that one silent drone makes the reading stale for the safety layer;
* ``now_s``: seconds since the end of the last ``reset`` (the flight's time 0, as in the simulator);
* ``advance(duration_s)``: sleeps until the next deadline (deadlines advance by exactly ``duration_s``: no
  drift; a step more than one period late restarts the schedule and counts in :attr:`overruns`);
* ``land``: ``send_notify_setpoint_stop``, high-level land to the floor, wait ``land_duration_s``, high-level
  stop and disarm; nothing else is sent to the drones afterwards but cflib's own link shutdown;
* ``close``: lands first if still flying, closes the links, writes ``setpoints.csv``, restores the signals.

A lost link, SIGINT/SIGTERM/SIGHUP (:mod:`~impedance_diffusion.backends.crazyflie.signals`) or any error raised
through the flight loop's :func:`~impedance_diffusion.backends.base.safe_flight` lands the whole swarm.

``dry_run=True`` replaces the radio by ideal drones (:class:`DryRunSwarm`): everything else runs the same,
and ``setpoints.csv`` holds exactly the stream the radio would have carried. The clock is real time unless a
:class:`~impedance_diffusion.backends.crazyflie.clock.VirtualClock` is given (an instant dry run).
"""

from __future__ import annotations

import logging
import threading
from pathlib import Path
from typing import Any

import numpy as np

from impedance_diffusion.backends.crazyflie.clock import Clock, MonotonicClock
from impedance_diffusion.backends.crazyflie.dry_run import DryRunSwarm
from impedance_diffusion.backends.crazyflie.links import SwarmLink
from impedance_diffusion.backends.crazyflie.mocap import MocapSource
from impedance_diffusion.backends.crazyflie.preflight import PreflightError
from impedance_diffusion.backends.crazyflie.radio import RadioSwarm
from impedance_diffusion.backends.crazyflie.setpoint_log import SetpointLog
from impedance_diffusion.backends.crazyflie.signals import FlightSignals
from impedance_diffusion.backends.crazyflie.swarm_file import SwarmFile
from impedance_diffusion.errors import BackendError
from impedance_diffusion.swarm_state import SwarmState

logger = logging.getLogger(__name__)

MIN_MOVE_DURATION_S = 0.5
"""Shortest high-level move of :meth:`CrazyflieBackend.reset`."""
SETTLE_S = 0.2
"""Extra wait after a high-level move or landing before the next command."""
FIRST_POSE_TIMEOUT_S = 2.0
"""Every drone must report a pose this soon after the preflight."""


class LinkLostError(BackendError):
    """The link to one drone was lost during the flight; the others were landed."""


class CrazyflieBackend:
    """A swarm of Crazyflies as a flight backend (see the module docstring).

    Args:
        swarm: the validated swarm file; drone 0 is its leader.
        dry_run: no radio: ideal drones receive the commands.
        factory: cflib ``Swarm`` factory (``construct(uri) -> SyncCrazyflie``); cflib's ``CachedCfFactory`` when
            None. Tests inject one here to replace the radio.
        mocap: motion-capture source for ``pose_source: mocap``; built from the swarm file when None.
        clock: the backend clock; real time when None.
        setpoints_csv: where :meth:`close` writes the setpoint stream; not written when None.
        arena: the mission's arena; when given, :meth:`reset` refuses to take off a drone that stands outside
            it or to move one to a start position outside it (the move is geofenced like the flight).
    """

    def __init__(
        self,
        swarm: SwarmFile,
        *,
        dry_run: bool = False,
        factory: Any = None,
        mocap: MocapSource | None = None,
        clock: Clock | None = None,
        setpoints_csv: str | Path | None = None,
        arena: Any = None,
    ) -> None:
        if not isinstance(swarm, SwarmFile):
            raise BackendError(f"CrazyflieBackend needs a SwarmFile, got {type(swarm).__name__}")
        self.swarm = swarm
        self.arena = arena
        self.num_drones = swarm.num_drones
        self.dry_run = bool(dry_run)
        self.clock: Clock = clock or MonotonicClock()
        self.signals = FlightSignals()
        self.setpoints = SetpointLog()
        self.setpoints_csv = Path(setpoints_csv) if setpoints_csv is not None else None
        self.overruns = 0
        self.link: SwarmLink
        if self.dry_run:
            self.link = DryRunSwarm(swarm.frame.to_world(swarm.initial_positions_m()), self.clock)
        else:
            self.link = RadioSwarm(swarm, self.clock, factory, mocap, wake=self.signals.wake)
        self._state = "new"  # new -> connected -> flying -> landed (-> flying ...); closed
        self._deadline_s: float | None = None
        self._origin_s = 0.0  # clock time at the end of the last reset(): time 0 of the flight
        self._lock = threading.RLock()

    # --- context manager --------------------------------------------------------------------------------

    def __enter__(self) -> CrazyflieBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- checks ---------------------------------------------------------------------------------------------

    @property
    def state(self) -> str:
        """``new``, ``connected``, ``flying``, ``landed`` or ``closed``."""
        return self._state

    @property
    def airborne(self) -> bool:
        """True from the take-off command until the landing: what an error must land."""
        return self._state == "flying"

    def _check_open(self) -> None:
        if self._state == "closed":
            raise BackendError("the Crazyflie backend is closed")

    def _check_started(self) -> None:
        self._check_open()
        if self._state == "new":
            raise BackendError("reset() the Crazyflie backend before flying")

    def _check_safe(self) -> None:
        """Raise a recorded signal or a lost link (the caller's safe_flight then lands)."""
        self.signals.check()
        lost = self.link.lost_links()
        if lost:
            i, why = next(iter(sorted(lost.items())))
            raise LinkLostError(f"link to drone {i} ({self.swarm.drones[i].uri}) lost: {why}")

    def _positions(self, positions_m: np.ndarray, what: str) -> np.ndarray:
        p = np.array(positions_m, float)
        if p.shape != (self.num_drones, 3) or not np.isfinite(p).all():
            raise BackendError(f"{what} must be finite, shape ({self.num_drones}, 3); got {p.shape}")
        return p

    def _check_inside_arena(self, arena_m: np.ndarray, what: str) -> None:
        """Refuse (before any command) a drone outside the arena's walls (when the backend knows the arena)."""
        if self.arena is None:
            return
        p = np.asarray(arena_m, float)
        inside = (
            (p[:, 0] >= 0)
            & (p[:, 0] <= self.arena.width_m)
            & (p[:, 1] >= 0)
            & (p[:, 1] <= self.arena.height_m)
        )
        if not inside.all():
            i = int(np.flatnonzero(~inside)[0])
            raise BackendError(
                f"drone {i} {self.swarm.drones[i].name} ({self.swarm.drones[i].uri}): {what} "
                f"{np.round(p[i, :2], 3).tolist()} is outside the {self.arena.width_m:g} m x "
                f"{self.arena.height_m:g} m arena: not flown"
            )

    def _wait(self, duration_s: float, interruptible: bool = True) -> None:
        self.clock.sleep_until(self.clock.now_s() + duration_s, self.signals.wake if interruptible else None)
        if interruptible:
            self._check_safe()

    # --- Backend protocol -----------------------------------------------------------------------------------

    def reset(self, initial_positions_m: np.ndarray) -> None:
        self._check_open()
        arena = self._positions(initial_positions_m, "initial positions")
        cfg = self.swarm
        if self._state == "new":
            self.link.connect()
            self._state = "connected"
            self._check_start_positions()
        target = cfg.frame.to_world(arena)
        self._check_inside_arena(arena, "its start position")
        if self._state in ("connected", "landed"):
            self._check_inside_arena(cfg.frame.to_arena(self._world_positions()), "where it stands")
            self.signals.install()
            self.link.arm()
            here = self._world_positions()
            takeoff = cfg.frame.to_arena(here)
            takeoff[:, 2] = cfg.flight_altitude_m
            self._state = "flying"  # from the take-off command on, an error lands
            self.link.takeoff(cfg.frame.to_world(takeoff)[:, 2], cfg.yaw_rad, cfg.takeoff_duration_s)
            self._wait(cfg.takeoff_duration_s + SETTLE_S)
        else:
            self._check_safe()
            self.link.notify_setpoint_stop()
        gaps = np.linalg.norm(target - self._world_positions(), axis=1)
        for i in np.flatnonzero(gaps > cfg.preflight.position_tolerance_m):
            logger.warning(
                "drone %d flies %.2f m to its start position %s", i, gaps[i], np.round(arena[i], 2)
            )
        distance = float(gaps.max())
        duration = max(distance / cfg.move_speed_m_s, MIN_MOVE_DURATION_S)
        self.link.go_to(target, cfg.yaw_rad, duration)
        self._wait(duration + SETTLE_S)
        self._origin_s = self._deadline_s = self.clock.now_s()

    def send_setpoints(
        self,
        positions_m: np.ndarray,
        velocity_m_s: np.ndarray | None = None,
        accel_m_s2: np.ndarray | None = None,
    ) -> None:
        self._check_started()
        self._check_safe()
        arena = self._positions(positions_m, "setpoints")
        if self._state != "flying":
            raise BackendError(
                f"setpoints need a flying swarm (reset() takes off); the swarm is {self._state}"
            )
        frame = self.swarm.frame
        world = frame.to_world(arena)
        if velocity_m_s is None and accel_m_s2 is None:
            self.link.send_positions(world, self.swarm.yaw_rad)
        else:
            zero = np.zeros_like(arena)
            vel, acc = (
                zero if v is None else frame.vector_to_world(self._positions(v, what))
                for v, what in ((velocity_m_s, "setpoint velocities"), (accel_m_s2, "setpoint accelerations"))
            )
            self.link.send_full_state(world, vel, acc, self.swarm.yaw_rad)
        self.setpoints.add(self.now_s(), world, self.swarm.yaw_rad)

    def read_poses(self) -> SwarmState:
        self._check_started()
        self._check_safe()
        pos, vel, t = self.link.poses()
        if not (np.isfinite(t).all() and np.isfinite(pos).all()):
            missing = int(np.flatnonzero(~np.isfinite(t) | ~np.isfinite(pos).all(axis=1))[0])
            raise BackendError(f"no pose from drone {missing} ({self.swarm.drones[missing].uri}) yet")
        frame = self.swarm.frame
        return SwarmState(
            pos_m=frame.to_arena(pos), vel_m_s=frame.vector_to_arena(vel), t_s=float(t.min()) - self._origin_s
        )

    def read_obstacle_positions(self) -> None:
        return None

    @property
    def paced_by_wall_clock(self) -> bool:
        """True on the real clock (:class:`MonotonicClock`), false on a virtual one."""
        return isinstance(self.clock, MonotonicClock)

    def now_s(self) -> float:
        """Seconds since the end of the last :meth:`reset` (negative before it)."""
        return self.clock.now_s() - self._origin_s

    def advance(self, duration_s: float) -> None:
        self._check_started()
        d = float(duration_s)
        if not np.isfinite(d) or d <= 0:
            raise BackendError(f"advance: duration_s must be finite and > 0; got {duration_s!r}")
        self._check_safe()
        now = self.clock.now_s()
        deadline = (self._deadline_s if self._deadline_s is not None else now) + d
        if now - deadline > d:  # more than one period late: restart the schedule rather than burst
            self.overruns += 1
            logger.debug("control step %.1f ms late", 1e3 * (now - deadline))
            deadline = now
        self._deadline_s = deadline
        self.clock.sleep_until(deadline, self.signals.wake if self._state == "flying" else None)
        if self._state == "flying":
            self._check_safe()

    def land(self) -> None:
        with self._lock:
            if self._state != "flying":
                return
            cfg = self.swarm
            self.signals.landing = True
            try:
                self.link.notify_setpoint_stop()
                floor = cfg.frame.to_arena(self._world_positions(allow_missing=True))
                floor[:, 2] = 0.0
                self.link.land(cfg.frame.to_world(floor)[:, 2], cfg.yaw_rad, cfg.land_duration_s)
                self._wait(cfg.land_duration_s + SETTLE_S, interruptible=False)
                self.link.stop_motors()
            finally:
                self._state = "landed"
                self.signals.restore()
            logger.info("swarm landed")

    def close(self) -> None:
        with self._lock:
            if self._state == "closed":
                return
            try:
                if self._state == "flying":
                    self.land()
            finally:
                self._state = "closed"
                try:
                    self.link.close()
                finally:
                    self.signals.restore()
                    self._write_setpoints()

    def _write_setpoints(self) -> None:
        """``setpoints.csv`` when a setpoint was sent; none (and none left from an earlier flight) otherwise."""
        if self.setpoints_csv is None:
            return
        if self.setpoints.num_batches:
            self.setpoints.write(self.setpoints_csv)
            return
        logger.info("no setpoint was sent: no %s", self.setpoints_csv.name)
        self.setpoints_csv.unlink(missing_ok=True)

    # --- helpers --------------------------------------------------------------------------------------------

    def _world_positions(self, allow_missing: bool = False) -> np.ndarray:
        pos, _, t = self.link.poses()
        if allow_missing:
            start = self.swarm.frame.to_world(self.swarm.initial_positions_m())
            return np.where(np.isfinite(pos), pos, start)
        return pos

    def _check_start_positions(self) -> None:
        """Wait for every drone's first pose; refuse one far from its ``initial_position_m``."""
        deadline = self.clock.now_s() + FIRST_POSE_TIMEOUT_S
        while True:
            pos, _, t = self.link.poses()
            if np.isfinite(t).all() and np.isfinite(pos).all():
                break
            if self.clock.now_s() > deadline:
                missing = int(np.flatnonzero(~np.isfinite(t))[0])
                raise PreflightError(f"no pose from drone {missing} ({self.swarm.drones[missing].uri})")
            self.clock.sleep_until(self.clock.now_s() + 0.01)
        arena = self.swarm.frame.to_arena(pos)
        tolerance = self.swarm.preflight.position_tolerance_m
        for i, drone in enumerate(self.swarm.drones):
            gap = float(np.hypot(*(arena[i, :2] - drone.initial_position_m)))
            if gap > tolerance:
                raise PreflightError(
                    f"drone {i} {drone.name} ({drone.uri}) is at {np.round(arena[i, :2], 3).tolist()} in the arena, "
                    f"{gap:.2f} m from its initial_position_m {list(drone.initial_position_m)}: "
                    "wrong URI order or frame?"
                )
