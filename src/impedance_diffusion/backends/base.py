"""The flight backend seam and the safety layer the flight loop adds to every backend.

A :class:`Backend` is whatever flies the drones: the embedded simulator, the crazyflow simulator, or real
Crazyflies over cflib. The control code only ever sees this protocol:

* context manager: ``with backend:`` closes it on the way out;
* ``reset(initial_positions_m)``: bring the N drones to hover at (N, 3) positions (simulators place them,
  hardware takes off and flies there);
* ``send_setpoints(positions_m)``: (N, 3) position setpoints, leader first;
* ``read_poses()``: latest :class:`~impedance_diffusion.swarm_state.SwarmState` (positions, velocities,
  timestamp in the backend clock), handed to the safety layer and the controller as it is;
* ``read_obstacle_positions()``: (O, 2) obstacle centres if the backend tracks them (motion capture, the
  simulator), None to fall back to the scenario's motion model;
* ``now_s()``: the backend clock; ``advance(duration_s)``: let that much time pass (a simulator integrates,
  hardware sleeps until then);
* ``land()``: bring every drone down (or stop it) safely; ``close()``: release resources (closing twice is
  harmless; flying a closed backend raises :class:`~impedance_diffusion.errors.BackendError`).

Every implementation passes the shared suite ``tests/unit/test_backend_conformance.py``.

Safety is independent of the backend (:class:`SafetyLayer`): setpoints are clipped to the arena (geofence), a
drone found outside the arena stops the flight, stale poses make every drone hold its last known position and,
if they stay stale, stop the flight; :func:`safe_flight` lands on any error or KeyboardInterrupt.
"""

from __future__ import annotations

import logging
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

    def send_setpoints(self, positions_m: np.ndarray) -> None: ...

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


class SafetyStopError(BackendError):
    """The safety layer stopped the flight; ``reason`` is ``"geofence"`` or ``"stale_poses"``."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class SafetyConfig:
    """Safety limits applied by the flight loop, whatever the backend.

    Attributes:
        geofence_margin_m: setpoints are clipped to the arena shrunk by this margin.
        geofence_stop_m: the flight stops when a drone is this far outside the arena.
        min_altitude_m, max_altitude_m: setpoint altitude bounds.
        stale_pose_timeout_s: poses older than this make every drone hold its last known position.
        stale_abort_s: poses older than this stop the flight.
    """

    geofence_margin_m: float = 0.05
    geofence_stop_m: float = 0.30
    min_altitude_m: float = 0.20
    max_altitude_m: float = 2.50
    stale_pose_timeout_s: float = 0.25
    stale_abort_s: float = 1.0

    def __post_init__(self) -> None:
        check_fields(self, check_non_negative, ("geofence_margin_m", "geofence_stop_m"))
        positive = ("min_altitude_m", "max_altitude_m", "stale_pose_timeout_s", "stale_abort_s")
        check_fields(self, check_positive, positive)
        if self.min_altitude_m >= self.max_altitude_m:
            raise field_error(
                "SafetyConfig", "min_altitude_m", self.min_altitude_m, "must be < max_altitude_m"
            )
        if self.stale_abort_s < self.stale_pose_timeout_s:
            raise field_error(
                "SafetyConfig", "stale_abort_s", self.stale_abort_s, "must be >= stale_pose_timeout_s"
            )


class Geofence:
    """Arena bounds for setpoints and positions."""

    def __init__(self, arena: Arena, config: SafetyConfig) -> None:
        m = config.geofence_margin_m
        self.low = np.array([m, m, config.min_altitude_m])
        self.high = np.array([arena.width_m - m, arena.height_m - m, config.max_altitude_m])
        self.arena = arena
        self.stop_m = config.geofence_stop_m

    def clip(self, setpoints_m: np.ndarray) -> np.ndarray:
        """(N, 3) setpoints clipped into the fence (a new array)."""
        return np.clip(setpoints_m, self.low, self.high)

    def violation(self, positions_m: np.ndarray) -> int | None:
        """Index of the first drone farther than ``geofence_stop_m`` outside the arena, else None."""
        p = np.asarray(positions_m, float)
        out = (
            (p[:, 0] < -self.stop_m)
            | (p[:, 0] > self.arena.width_m + self.stop_m)
            | (p[:, 1] < -self.stop_m)
            | (p[:, 1] > self.arena.height_m + self.stop_m)
        )
        idx = np.flatnonzero(out)
        return int(idx[0]) if idx.size else None


class PoseWatchdog:
    """Classifies a pose reading as ``"fresh"``, ``"stale"`` (hold) or ``"abort"`` by its age."""

    def __init__(self, config: SafetyConfig) -> None:
        self.timeout_s = config.stale_pose_timeout_s
        self.abort_s = config.stale_abort_s

    def status(self, reading: SwarmState, now_s: float) -> str:
        age = reading.age_s(now_s)
        if age > self.abort_s:
            return "abort"
        return "stale" if age > self.timeout_s else "fresh"


class SafetyLayer:
    """Geofence + watchdog between the controller and the backend.

    Use :meth:`check` on every reading before control, and :meth:`filter` on every setpoint batch.
    """

    def __init__(self, arena: Arena, config: SafetyConfig | None = None) -> None:
        self.config = config or SafetyConfig()
        self.geofence = Geofence(arena, self.config)
        self.watchdog = PoseWatchdog(self.config)
        self.hold_m: np.ndarray | None = None
        self.num_stale_steps = 0
        self.num_clipped_steps = 0

    def check(self, reading: SwarmState, now_s: float) -> str:
        """Watchdog status of ``reading``; raises :class:`SafetyStopError` on abort or a geofence breach."""
        status = self.watchdog.status(reading, now_s)
        if status == "abort":
            raise SafetyStopError("stale_poses", f"poses are {reading.age_s(now_s):.3f} s old")
        if status == "fresh":
            drone = self.geofence.violation(reading.pos_m)
            if drone is not None:
                raise SafetyStopError("geofence", f"drone {drone} left the arena at {reading.pos_m[drone]}")
            self.hold_m = np.asarray(reading.pos_m, float).copy()
        else:
            self.num_stale_steps += 1
        return status

    def filter(self, setpoints_m: np.ndarray, status: str) -> np.ndarray:
        """Setpoints to send: the hold positions while stale, else ``setpoints_m``; always fence-clipped."""
        if status != "fresh" and self.hold_m is not None:
            setpoints_m = self.hold_m
        clipped = self.geofence.clip(setpoints_m)
        if not np.array_equal(clipped, setpoints_m):
            self.num_clipped_steps += 1
        return clipped


@contextmanager
def safe_flight(backend: Backend) -> Iterator[Backend]:
    """Enter ``backend``; on any exception (KeyboardInterrupt too) land, then re-raise; always close."""
    with backend:
        try:
            yield backend
        except BaseException as exc:
            logger.warning("flight interrupted (%s): landing", type(exc).__name__)
            try:
                backend.land()
            except Exception:  # noqa: BLE001 - landing is best effort; the original error matters more
                logger.exception("landing after an error failed")
            raise
