"""The flight backend seam and the safety layer the flight loop adds to every backend.

A :class:`Backend` is whatever flies the drones: the embedded simulator, the crazyflow simulator, or real
Crazyflies over cflib. The control code only ever sees this protocol:

* context manager: ``with backend:`` closes it on the way out;
* ``reset(initial_positions_m)``: bring the N drones to hover at (N, 3) positions (simulators place them,
  hardware takes off and flies there);
* ``send_setpoints(positions_m, velocity_m_s=None, accel_m_s2=None)``: (N, 3) position setpoints, leader
  first, with the shaped setpoints' (N, 3) velocity and acceleration feed-forward when the controller has them
  (:mod:`~impedance_diffusion.control.shaping`; a backend whose drones track positions only may ignore them);
* ``read_poses()``: latest :class:`~impedance_diffusion.swarm_state.SwarmState` (positions, velocities,
  timestamp in the backend clock), handed to the safety layer and the controller as it is;
* ``read_obstacle_positions()``: (O, 2) obstacle centres if the backend tracks them (motion capture, the
  simulator), None to fall back to the scenario's motion model;
* ``now_s()``: the backend clock; ``advance(duration_s)``: let that much time pass (a simulator integrates,
  hardware sleeps until then);
* ``land()``: bring every drone down (or stop it) safely; ``close()``: release resources (closing twice is
  harmless; flying a closed backend raises :class:`~impedance_diffusion.errors.BackendError`).

Every implementation passes the shared suite ``tests/unit/test_backend_conformance.py``.

Safety is independent of the backend (:class:`SafetyLayer`): setpoints are clipped to the arena (geofence); a
drone outside the walls, above the ceiling or below the floor stops the flight; a non-finite pose or setpoint
stops it before anything is sent; stale poses (old, from the future, or frozen while the drone is commanded to
move) make every drone hold its last known position and, if they stay stale, stop the flight
(:data:`SAFETY_STOP_REASONS`). :func:`safe_flight` lands on any error, KeyboardInterrupt, SIGTERM or SIGHUP.
"""

from __future__ import annotations

import logging
import math
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from impedance_diffusion.errors import BackendError, field_error
from impedance_diffusion.swarm_state import SwarmState
from impedance_diffusion.validation import check_fields, check_non_negative, check_positive
from impedance_diffusion.world.scenario import Arena

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class CollisionEvent:
    """Onset of a contact between a drone's body and an obstacle footprint or another drone.

    Attributes:
        t_s: time of onset.
        drone: index of the drone (0 = leader).
        kind: ``"obstacle"`` or ``"drone"``.
        other: obstacle name, or the other drone's index as a string.
        obstacle_class: the obstacle's class (``"drone"`` for drone--drone contacts).
        penetration_m: how deep the bodies overlap at onset (>= 0).
    """

    t_s: float
    drone: int
    kind: str
    other: str
    obstacle_class: str
    penetration_m: float

    def to_dict(self) -> dict[str, object]:
        return {
            "t_s": self.t_s,
            "drone": self.drone,
            "kind": self.kind,
            "other": self.other,
            "obstacle_class": self.obstacle_class,
            "penetration_m": self.penetration_m,
        }


@runtime_checkable
class Backend(Protocol):
    """Anything that flies N drones from position setpoints (see the module docstring)."""

    num_drones: int

    def __enter__(self) -> Backend: ...

    def __exit__(self, *exc: object) -> None: ...

    def reset(self, initial_positions_m: np.ndarray) -> None: ...

    def send_setpoints(
        self,
        positions_m: np.ndarray,
        velocity_m_s: np.ndarray | None = None,
        accel_m_s2: np.ndarray | None = None,
    ) -> None: ...

    def read_poses(self) -> SwarmState: ...

    def read_obstacle_positions(self) -> np.ndarray | None: ...

    def now_s(self) -> float: ...

    def advance(self, duration_s: float) -> None: ...

    def land(self) -> None: ...

    def close(self) -> None: ...


@runtime_checkable
class CollisionReporter(Protocol):
    """A backend that detects contacts itself (simulators): every onset since :meth:`Backend.reset`."""

    def collisions(self) -> list[CollisionEvent]: ...


@runtime_checkable
class GroundTruthSource(Protocol):
    """A backend that knows the true poses (simulators), used for evaluation, never for control."""

    def true_poses(self) -> SwarmState: ...


@runtime_checkable
class WallClockPaced(Protocol):
    """A backend that may run on the wall clock (hardware and its dry run): a control step that takes longer
    than its period costs flight time there, so slow work (perceiving camera frames) must not run inside it."""

    @property
    def paced_by_wall_clock(self) -> bool: ...


class SafetyStopError(BackendError):
    """The safety layer stopped the flight; ``reason`` is one of :data:`SAFETY_STOP_REASONS`."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


SAFETY_STOP_REASONS = ("geofence", "geofence_ceiling", "geofence_floor", "non_finite", "stale_poses")
"""Why the safety layer can stop a flight (the flight's ``failure_reason``):

* ``"geofence"``: a drone is more than ``geofence_stop_m`` outside the arena's walls;
* ``"geofence_ceiling"``: a drone is above ``ceiling_m``;
* ``"geofence_floor"``: a drone is below ``floor_margin_m`` (fallen, or a pose under the floor);
* ``"non_finite"``: a pose (position or velocity), the backend clock or a setpoint batch holds a NaN or an
  infinity; it is never sent on;
* ``"stale_poses"``: poses older than ``stale_abort_s``, or stale (old, from the future, or frozen while the
  drone is commanded to move) for longer than ``stale_bound_s`` in a row.
"""


class FlightSignalInterrupt(KeyboardInterrupt):
    """SIGTERM or SIGHUP arrived during a flight (:func:`safe_flight`); handled like Ctrl-C.

    It is a :class:`KeyboardInterrupt`, so everything that lands, keeps partial results or exits on Ctrl-C
    (the command line: exit code 130) does the same for these signals. ``reason`` is ``"signal"``.
    """

    reason = "signal"

    def __init__(self, signal_name: str) -> None:
        super().__init__(f"{signal_name} received during the flight: the swarm was landed")
        self.signal_name = signal_name


@dataclass(frozen=True)
class SafetyConfig:
    """Safety limits applied by the flight loop, whatever the backend.

    Attributes:
        geofence_margin_m: setpoints are clipped to the arena shrunk by this margin (horizontally).
        geofence_stop_m: the flight stops when a drone is this far outside the arena's walls.
        min_altitude_m, max_altitude_m: setpoint altitude bounds (``max_altitude_m <= ceiling_m``).
        ceiling_m: the flight stops (``"geofence_ceiling"``) when a drone is above this altitude.
        floor_margin_m: the flight stops (``"geofence_floor"``) when a drone is below this altitude
            (``< min_altitude_m``).
        stale_pose_timeout_s: poses older than this make every drone hold its last known position.
        stale_abort_s: poses older than this stop the flight.
        stale_bound_s: poses stale for longer than this in a row (whatever made them stale) stop the flight.
        future_tolerance_s: a pose stamped more than this after the backend clock (negative age) is stale.
        frozen_window_s, frozen_command_m, frozen_epsilon_m: a drone's position is frozen (its poses are
            stale) when, over the last ``frozen_window_s``, every setpoint sent to it was more than
            ``frozen_command_m`` from where it was measured at the window's start while every measured
            position stayed within ``frozen_epsilon_m`` of it; it stays frozen until it moves by more than
            ``frozen_epsilon_m``.
    """

    geofence_margin_m: float = 0.05
    geofence_stop_m: float = 0.30
    min_altitude_m: float = 0.20
    max_altitude_m: float = 1.80
    ceiling_m: float = 2.0
    floor_margin_m: float = 0.05
    stale_pose_timeout_s: float = 0.25
    stale_abort_s: float = 1.0
    stale_bound_s: float = 1.0
    future_tolerance_s: float = 0.001
    frozen_window_s: float = 0.5
    frozen_command_m: float = 0.05
    frozen_epsilon_m: float = 1e-4

    def __post_init__(self) -> None:
        non_negative = ("geofence_margin_m", "geofence_stop_m", "floor_margin_m", "future_tolerance_s")
        check_fields(self, check_non_negative, non_negative)
        positive = (
            "min_altitude_m",
            "max_altitude_m",
            "ceiling_m",
            "stale_pose_timeout_s",
            "stale_abort_s",
            "stale_bound_s",
            "frozen_window_s",
            "frozen_command_m",
            "frozen_epsilon_m",
        )
        check_fields(self, check_positive, positive)
        for name, value, bound, reason in (
            ("min_altitude_m", self.min_altitude_m, self.max_altitude_m, "must be < max_altitude_m"),
            ("max_altitude_m", self.max_altitude_m, self.ceiling_m, "must be <= ceiling_m"),
            ("floor_margin_m", self.floor_margin_m, self.min_altitude_m, "must be < min_altitude_m"),
            ("frozen_epsilon_m", self.frozen_epsilon_m, self.frozen_command_m, "must be < frozen_command_m"),
        ):
            if value > bound or (value == bound and name != "max_altitude_m"):
                raise field_error("SafetyConfig", name, value, f"{reason} ({bound:g})")
        if self.stale_abort_s < self.stale_pose_timeout_s:
            raise field_error(
                "SafetyConfig", "stale_abort_s", self.stale_abort_s, "must be >= stale_pose_timeout_s"
            )


class Geofence:
    """Arena bounds for setpoints and positions: the walls, the floor and the ceiling."""

    def __init__(self, arena: Arena, config: SafetyConfig) -> None:
        m = config.geofence_margin_m
        self.low = np.array([m, m, config.min_altitude_m])
        self.high = np.array([arena.width_m - m, arena.height_m - m, config.max_altitude_m])
        self.arena = arena
        self.stop_m = config.geofence_stop_m
        self.ceiling_m = config.ceiling_m
        self.floor_m = config.floor_margin_m

    def clip(self, setpoints_m: np.ndarray) -> np.ndarray:
        """(N, 3) setpoints clipped into the fence (a new array)."""
        return np.clip(setpoints_m, self.low, self.high)

    def violation(self, positions_m: np.ndarray) -> int | None:
        """Index of the first drone farther than ``geofence_stop_m`` outside the arena's walls, else None."""
        p = np.asarray(positions_m, float)
        out = (
            (p[:, 0] < -self.stop_m)
            | (p[:, 0] > self.arena.width_m + self.stop_m)
            | (p[:, 1] < -self.stop_m)
            | (p[:, 1] > self.arena.height_m + self.stop_m)
        )
        idx = np.flatnonzero(out)
        return int(idx[0]) if idx.size else None

    def breach(self, positions_m: np.ndarray) -> tuple[str, int] | None:
        """``(reason, drone)`` of the first breach (walls, then ceiling, then floor), else None.

        Reasons: ``"geofence"`` (walls), ``"geofence_ceiling"`` (above ``ceiling_m``), ``"geofence_floor"``
        (below ``floor_margin_m``).
        """
        wall = self.violation(positions_m)
        if wall is not None:
            return "geofence", wall
        z = np.asarray(positions_m, float)[:, 2]
        for reason, out in (("geofence_ceiling", z > self.ceiling_m), ("geofence_floor", z < self.floor_m)):
            idx = np.flatnonzero(out)
            if idx.size:
                return reason, int(idx[0])
        return None


class PoseWatchdog:
    """Classifies a pose reading as ``"fresh"``, ``"stale"`` (hold) or ``"abort"`` by its age.

    A reading from the future (age below ``-future_tolerance_s``) is ``"stale"``.
    """

    def __init__(self, config: SafetyConfig) -> None:
        self.timeout_s = config.stale_pose_timeout_s
        self.abort_s = config.stale_abort_s
        self.future_s = config.future_tolerance_s

    def status(self, reading: SwarmState, now_s: float) -> str:
        age = reading.age_s(now_s)
        if age > self.abort_s:
            return "abort"
        return "stale" if age > self.timeout_s or age < -self.future_s else "fresh"


class FrozenPoseDetector:
    """Finds drones whose measured position stands still while their setpoints ask them to move.

    See :class:`SafetyConfig` (``frozen_window_s``, ``frozen_command_m``, ``frozen_epsilon_m``). Feed it every
    fresh reading (:meth:`observe`) and every setpoint batch sent after it (:meth:`sent`); :meth:`clear` after
    a gap in the fresh readings.
    """

    def __init__(self, config: SafetyConfig) -> None:
        self.window_s = config.frozen_window_s
        self.command_m = config.frozen_command_m
        self.epsilon_m = config.frozen_epsilon_m
        self._history: list[tuple[float, np.ndarray, np.ndarray | None]] = []  # (t_s, pos (N, 3), sent)
        self.frozen_at_m: dict[int, np.ndarray] = {}

    def clear(self) -> None:
        """Forget the window (the readings had a gap); drones found frozen stay frozen."""
        self._history = []

    def sent(self, setpoints_m: np.ndarray) -> None:
        """Record the (N, 3) setpoints sent after the latest observed reading."""
        if self._history and self._history[-1][2] is None:
            t, pos, _ = self._history[-1]
            self._history[-1] = (t, pos, np.array(setpoints_m, float))

    def observe(self, pos_m: np.ndarray, now_s: float) -> list[int]:
        """Add a fresh (N, 3) reading at ``now_s``; returns the drones frozen now (sorted)."""
        pos = np.array(pos_m, float)
        for drone, where in list(self.frozen_at_m.items()):
            if drone < len(pos) and np.linalg.norm(pos[drone] - where) > self.epsilon_m:
                del self.frozen_at_m[drone]  # it moves again
                self._history = []
        if self.frozen_at_m:
            return sorted(self.frozen_at_m)
        history = self._history
        while len(history) > 1 and history[1][0] <= now_s - self.window_s:
            history.pop(0)
        frozen: list[int] = []
        if history and history[0][0] <= now_s - self.window_s + 1e-9:
            start = history[0][1]
            sent = [s for _, _, s in history if s is not None]
            if len(sent) == len(history) and start.shape == pos.shape:
                measured = np.stack([p for _, p, _ in history] + [pos])  # (K + 1, N, 3)
                still = np.linalg.norm(measured - start, axis=2).max(axis=0) < self.epsilon_m
                commanded = np.linalg.norm(np.stack(sent) - start, axis=2).min(axis=0) > self.command_m
                frozen = [int(i) for i in np.flatnonzero(still & commanded)]
        for drone in frozen:
            self.frozen_at_m[drone] = pos[drone].copy()
        if frozen:
            self._history = []
        else:
            history.append((float(now_s), pos, None))
        return frozen


class SafetyLayer:
    """Geofence + watchdog between the controller and the backend.

    Use :meth:`check` on every reading before control, and :meth:`filter` on every setpoint batch. A reading
    is stale when it is older than ``stale_pose_timeout_s``, from the future, or a drone's position is frozen
    (:class:`FrozenPoseDetector`); while stale every drone holds its last fresh position, and stale readings
    for longer than ``stale_bound_s`` in a row stop the flight (``"stale_poses"``), as do readings older than
    ``stale_abort_s``. Non-finite poses, clocks or setpoints stop it at once (``"non_finite"``), before
    anything is sent; so does a drone outside the walls, above the ceiling or below the floor.
    """

    def __init__(self, arena: Arena, config: SafetyConfig | None = None) -> None:
        self.config = config or SafetyConfig()
        self.geofence = Geofence(arena, self.config)
        self.watchdog = PoseWatchdog(self.config)
        self.frozen = FrozenPoseDetector(self.config)
        self.hold_m: np.ndarray | None = None
        self.num_stale_steps = 0
        self.num_clipped_steps = 0
        self.stale_since_s: float | None = None
        self.stale_why = ""
        altitude = float(arena.altitude_m)
        if not self.config.min_altitude_m <= altitude <= self.config.max_altitude_m:
            raise field_error(
                "SafetyLayer",
                "arena.altitude_m",
                altitude,
                f"must be within the setpoint altitudes [{self.config.min_altitude_m:g}, "
                f"{self.config.max_altitude_m:g}] m (ceiling {self.config.ceiling_m:g} m)",
            )

    def check(self, reading: SwarmState, now_s: float) -> str:
        """Watchdog status of ``reading`` (``"fresh"`` or ``"stale"``).

        Raises:
            SafetyStopError: non-finite pose or clock, poses too old or stale too long, a geofence breach.
        """
        finite = np.isfinite(reading.pos_m).all(axis=1) & np.isfinite(reading.vel_m_s).all(axis=1)
        if not finite.all():
            raise SafetyStopError(
                "non_finite", f"drone {int(np.flatnonzero(~finite)[0])}'s pose is not finite"
            )
        if not math.isfinite(now_s):
            raise SafetyStopError("non_finite", f"the backend clock reads {now_s}")
        status = self.watchdog.status(reading, now_s)
        age = reading.age_s(now_s)
        if status == "abort":
            raise SafetyStopError("stale_poses", f"poses are {age:.3f} s old")
        why = ""
        if status == "fresh":
            frozen = self.frozen.observe(reading.pos_m, now_s)
            if frozen:
                status, why = "stale", f"drone {frozen[0]}'s position is frozen while it is commanded to move"
        else:
            self.frozen.clear()
            why = f"poses are from {-age:.3f} s in the future" if age < 0 else f"poses are {age:.3f} s old"
        if status == "fresh":
            breach = self.geofence.breach(reading.pos_m)
            if breach is not None:
                reason, drone = breach
                raise SafetyStopError(reason, f"drone {drone} left the geofence at {reading.pos_m[drone]}")
            self.hold_m = np.asarray(reading.pos_m, float).copy()
            self.stale_since_s = None
            return status
        self.num_stale_steps += 1
        if self.stale_since_s is None:
            self.stale_since_s, self.stale_why = float(now_s), why
            logger.warning("stale poses (%s): holding", why)
        elif now_s - self.stale_since_s > self.config.stale_bound_s:
            raise SafetyStopError(
                "stale_poses", f"poses stale for {now_s - self.stale_since_s:.3f} s ({self.stale_why})"
            )
        return status

    def filter(self, setpoints_m: np.ndarray, status: str) -> np.ndarray:
        """Setpoints to send: the hold positions while stale, else ``setpoints_m``; always fence-clipped.

        Raises:
            SafetyStopError: ``"non_finite"`` when a setpoint holds a NaN or an infinity (nothing is sent).
        """
        if status != "fresh" and self.hold_m is not None:
            setpoints_m = self.hold_m
        setpoints_m = np.asarray(setpoints_m, float)
        if not np.isfinite(setpoints_m).all():
            bad = int(np.flatnonzero(~np.isfinite(setpoints_m).reshape(len(setpoints_m), -1).all(axis=1))[0])
            raise SafetyStopError("non_finite", f"drone {bad}'s setpoint {setpoints_m[bad]} is not finite")
        clipped = self.geofence.clip(setpoints_m)
        if not np.array_equal(clipped, setpoints_m):
            self.num_clipped_steps += 1
        if status == "fresh":
            self.frozen.sent(clipped)
        return clipped


HANDLED_SIGNALS = ("SIGTERM", "SIGHUP")
"""Signals that :func:`safe_flight` turns into :class:`FlightSignalInterrupt` (SIGINT is Ctrl-C already)."""


class _FlightSignals:
    """SIGTERM/SIGHUP handlers for the duration of one flight (main thread only)."""

    def __init__(self) -> None:
        self.previous: dict[int, object] = {}
        self.landing = False
        self.pending: str | None = None

    def install(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            logger.debug("not on the main thread: SIGTERM/SIGHUP keep their handlers during the flight")
            return
        for name in HANDLED_SIGNALS:
            number = getattr(signal, name, None)
            if number is not None:
                self.previous[number] = signal.signal(number, self._handle)

    def restore(self) -> None:
        for number, handler in self.previous.items():
            signal.signal(number, handler)  # type: ignore[arg-type]
        self.previous = {}

    def _handle(self, number: int, frame: object) -> None:
        name = signal.Signals(number).name
        if self.landing:
            logger.warning("%s received while landing: the landing goes on", name)
            self.pending = self.pending or name
            return
        logger.warning("%s received: landing the swarm", name)
        raise FlightSignalInterrupt(name)


@contextmanager
def safe_flight(backend: Backend) -> Iterator[Backend]:
    """Enter ``backend``; on any exception (KeyboardInterrupt too) land, then re-raise; always close.

    A backend that says it is not ``airborne`` (an optional bool property: False while nothing has taken off)
    is not landed and no landing is announced; a backend without the property is always landed.

    For the duration of the flight (main thread only) SIGTERM and SIGHUP raise :class:`FlightSignalInterrupt`
    (a ``KeyboardInterrupt``) where the flight is, so they land the swarm like Ctrl-C; the previous handlers
    are restored after the backend is closed. A signal that arrives while landing or closing does not stop
    that: it is raised once the backend is closed (if nothing else is being raised).
    """
    signals = _FlightSignals()
    signals.install()
    failed = False
    try:
        with backend:
            try:
                yield backend
            except BaseException as exc:
                failed = True
                signals.landing = True
                if not getattr(backend, "airborne", True):
                    logger.debug("flight stopped before take-off (%s): nothing to land", type(exc).__name__)
                    raise
                logger.warning("flight interrupted (%s): landing", type(exc).__name__)
                try:
                    backend.land()
                except Exception:  # noqa: BLE001 - landing is best effort; the original error matters more
                    logger.exception("landing after an error failed")
                raise
            finally:
                signals.landing = True
    finally:
        signals.restore()
    if signals.pending is not None and not failed:
        raise FlightSignalInterrupt(signals.pending)
