"""Tracking perceived obstacles from frame to frame: stable names and velocities for moving classes.

:class:`PerceivedWorldTracker` takes one :class:`~impedance_diffusion.semantics.world.PerceivedWorld` per frame
(a sequence of images, or perceived worlds built from a pose stream). The obstacles of the tracked classes
(humans by default) are associated to the existing tracks by nearest neighbour, one to one, inside a gate of
``gate_m``; an unmatched obstacle starts a track, a track unseen for more than ``max_missed`` frames ends. Each
track's velocity is the least-squares slope of its last ``window`` positions over time.

The world returned by :meth:`PerceivedWorldTracker.update` names every tracked obstacle after its track (the
same name in every frame, so the parameter source stays keyed by it) and gives a moving one (speed above
``min_speed_m_s``) a constant-velocity :class:`~impedance_diffusion.world.scenario.Motion` from its current
position towards the arena edge: a controller flying that world (``flight.loop.fly(...,
perceived_obstacles=...)``) sees it walk on at the estimated velocity from the frame's time on.
"""

from __future__ import annotations

import math
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import linear_sum_assignment

from impedance_diffusion.errors import ConfigError, InputError, short_repr
from impedance_diffusion.semantics.association import ObstacleAssignment, PerceivedParameters
from impedance_diffusion.semantics.world import PerceivedObstacle, PerceivedWorld, perceive_world
from impedance_diffusion.world.scenario import MAX_MOTION_SPEED_M_S, Arena, Motion


@dataclass(frozen=True)
class TrackerConfig:
    """Settings of :class:`PerceivedWorldTracker`.

    Attributes:
        gate_m: an obstacle farther than this from a track's predicted position never joins it, metres.
        tracked_classes: classes that are tracked (others keep their per-frame names and stand still).
        window: positions used for the velocity fit (>= 2).
        max_missed: frames a track survives without a matching obstacle.
        min_speed_m_s: a track slower than this is reported standing (no motion).
    """

    gate_m: float = 0.5
    tracked_classes: frozenset[str] = field(default_factory=lambda: frozenset({"human"}))
    window: int = 5
    max_missed: int = 3
    min_speed_m_s: float = 0.05

    def __post_init__(self) -> None:
        checks = {
            "gate_m": isinstance(self.gate_m, int | float) and math.isfinite(self.gate_m) and self.gate_m > 0,
            "window": isinstance(self.window, int) and 2 <= self.window <= 1000,
            "max_missed": isinstance(self.max_missed, int) and 0 <= self.max_missed <= 1000,
            "min_speed_m_s": isinstance(self.min_speed_m_s, int | float)
            and 0 <= self.min_speed_m_s <= MAX_MOTION_SPEED_M_S,
            "tracked_classes": isinstance(self.tracked_classes, frozenset),
        }
        for name, ok in checks.items():
            if not ok:
                value = getattr(self, name)
                raise ConfigError(f"TrackerConfig: field '{name}' = {short_repr(value)}: out of range")


@dataclass
class Track:
    """One tracked obstacle: its name, class and the (time, position) history it was seen at."""

    name: str
    class_name: str
    times_s: list[float]
    points_m: list[tuple[float, float]]
    missed: int = 0

    def velocity_m_s(self, window: int) -> np.ndarray:
        """(2,) least-squares velocity over the last ``window`` observations (zero with fewer than two)."""
        t = np.asarray(self.times_s[-window:], float)
        p = np.asarray(self.points_m[-window:], float)
        if len(t) < 2 or np.ptp(t) <= 0:
            return np.zeros(2)
        tc = t - t.mean()
        return (tc[:, None] * (p - p.mean(axis=0))).sum(axis=0) / float((tc**2).sum())

    def predict_m(self, t_s: float, window: int, max_horizon_s: float = 1.0) -> np.ndarray:
        """(2,) position extrapolated to ``t_s`` at the fitted velocity (at most ``max_horizon_s`` ahead)."""
        horizon = min(max(t_s - self.times_s[-1], 0.0), max_horizon_s)
        return np.asarray(self.points_m[-1], float) + self.velocity_m_s(window) * horizon


class PerceivedWorldTracker:
    """Associates the tracked classes' obstacles frame to frame and estimates their velocities.

    Args:
        arena: the floor (a moving obstacle's extrapolated motion ends at its edge).
        config: gate, window and classes (defaults when None).
    """

    def __init__(self, arena: Arena, config: TrackerConfig | None = None) -> None:
        self.arena = arena
        self.config = config if config is not None else TrackerConfig()
        self.tracks: list[Track] = []
        self._last_t: float | None = None
        self._next_id = 1

    @property
    def last_time_s(self) -> float | None:
        """Time of the last frame fed to :meth:`update` (None before the first)."""
        return self._last_t

    def velocities_m_s(self) -> dict[str, np.ndarray]:
        """Track name -> (2,) estimated velocity, m/s."""
        return {tr.name: tr.velocity_m_s(self.config.window) for tr in self.tracks}

    def update(self, world: PerceivedWorld, t_s: float) -> PerceivedWorld:
        """Feed the world perceived at time ``t_s`` (increasing); return it with track names and motions.

        Raises:
            InputError: a time not after the previous frame's.
        """
        if not math.isfinite(t_s) or (self._last_t is not None and t_s <= self._last_t):
            raise InputError(f"PerceivedWorldTracker.update: t_s = {short_repr(t_s)} must increase, finite")
        self._last_t = float(t_s)
        cfg = self.config
        tracked = [i for i, item in enumerate(world.items) if item.class_name in cfg.tracked_classes]
        names: dict[int, str] = {}
        used: set[int] = set()
        if tracked and self.tracks:
            pred = np.array([tr.predict_m(t_s, cfg.window) for tr in self.tracks])
            obs = np.array([[world.items[i].obstacle.x_m, world.items[i].obstacle.y_m] for i in tracked])
            dist = np.linalg.norm(pred[:, None, :] - obs[None, :, :], axis=2)
            same = np.array(
                [[tr.class_name == world.items[i].class_name for i in tracked] for tr in self.tracks]
            )
            cost = np.where((dist <= cfg.gate_m) & same, dist, 1e6)
            for r, c in zip(*linear_sum_assignment(cost), strict=True):
                if cost[r, c] < 1e6:
                    names[tracked[c]] = self.tracks[r].name
                    used.add(int(r))
        for r, tr in enumerate(self.tracks):
            if r not in used:
                tr.missed += 1
        self.tracks = [tr for tr in self.tracks if tr.missed <= cfg.max_missed]
        by_name = {tr.name: tr for tr in self.tracks}
        for i in tracked:
            item = world.items[i]
            if i not in names:
                names[i] = f"{item.class_name}_track_{self._next_id}"
                self._next_id += 1
                by_name[names[i]] = Track(names[i], item.class_name, [], [])
                self.tracks.append(by_name[names[i]])
            tr = by_name[names[i]]
            tr.times_s.append(float(t_s))
            tr.points_m.append((item.obstacle.x_m, item.obstacle.y_m))
            tr.missed = 0
        items = []
        for i, item in enumerate(world.items):
            if i not in names:
                items.append(item)
                continue
            velocity = by_name[names[i]].velocity_m_s(cfg.window)
            obstacle = replace(item.obstacle, name=names[i], motion=self._motion(item, velocity))
            items.append(replace(item, obstacle=obstacle))
        assignments = [
            ObstacleAssignment(it.obstacle.name, it.class_name, it.params, it.detection_index, None)
            for it in items
        ]
        return replace(
            world, items=tuple(items), parameters=PerceivedParameters(assignments, world.parameters.table)
        )

    def _motion(self, item: PerceivedObstacle, velocity_m_s: np.ndarray) -> Motion | None:
        """Constant velocity from the obstacle's position to where that line leaves the arena."""
        speed = float(np.hypot(*velocity_m_s))
        if speed < self.config.min_speed_m_s:
            return None
        speed = min(speed, MAX_MOTION_SPEED_M_S)
        start = np.array([item.obstacle.x_m, item.obstacle.y_m])
        direction = velocity_m_s / np.hypot(*velocity_m_s)
        size = np.array([self.arena.width_m, self.arena.height_m])
        steps = []
        for axis in range(2):
            if direction[axis] > 1e-12:
                steps.append((size[axis] - start[axis]) / direction[axis])
            elif direction[axis] < -1e-12:
                steps.append(-start[axis] / direction[axis])
        reach = max(min(steps, default=0.0), 0.0)
        if reach <= 1e-6:
            return None
        end = np.clip(start + direction * reach, 0.0, size)
        return Motion(((float(end[0]), float(end[1])),), speed, loop=False)


class PerceivedPoseStream:
    """A pose stream of a perceived world's obstacles, updated from camera frames as time goes on.

    Call it with a time to get the (O, 2) centres of ``world.obstacles`` then (the ``perceived_positions``
    argument of ``flight.loop.fly``). Every ``frame_period_s`` it perceives a new frame (``frames(t_s)`` gives
    the camera's image at ``t_s``) and feeds it to ``tracker``; an obstacle whose name is a track follows the
    track (its last position, extrapolated at the track's velocity up to the asked time); the others stay where
    ``world`` has them.

    With ``background``, frames are perceived on a worker thread and a call never waits for one: it feeds the
    tracker the frame perceived since the last call (at the time the frame was taken, so the track's velocity
    and its extrapolation over the perception's latency stay right) and starts the next due frame if none is
    being perceived. That is for a backend on the wall clock, whose control steps must keep their period while
    a frame takes longer than it to perceive (:class:`~impedance_diffusion.backends.base.WallClockPaced`);
    without it, every call that finds a frame due perceives it first (the flight is the same whatever the
    machine's speed). Call :meth:`close` after the flight.

    Args:
        world: the perceived world the controller flies, already passed through ``tracker`` (track names).
        frames: ``t_s -> (H, W, 3) uint8`` image of ``camera`` at that time.
        camera, reader, retriever, arena: as for :func:`~impedance_diffusion.semantics.world.perceive_world`.
        tracker: the tracker that named ``world``'s obstacles.
        frame_period_s: time between perceived frames, s (with ``background``, longer where a frame takes
            longer to perceive).
        config: perception settings of the frames.
        background: perceive on a worker thread (see above).
    """

    def __init__(
        self,
        world: PerceivedWorld,
        frames,
        camera,
        reader,
        retriever,
        arena: Arena,
        tracker: PerceivedWorldTracker,
        frame_period_s: float = 0.25,
        config=None,
        background: bool = False,
    ) -> None:
        if not (math.isfinite(frame_period_s) and frame_period_s > 0):
            raise ConfigError(
                f"PerceivedPoseStream: field 'frame_period_s' = {short_repr(frame_period_s)}: must be > 0"
            )
        self.world, self.frames, self.camera = world, frames, camera
        self.reader, self.retriever, self.arena = reader, retriever, arena
        self.tracker, self.frame_period_s, self.config = tracker, float(frame_period_s), config
        self.base_m = np.array([[o.x_m, o.y_m] for o in world.obstacles], dtype=float).reshape(-1, 2)
        self._last_frame_t = tracker.last_time_s
        self.frames_perceived = 0
        self._worker = (
            ThreadPoolExecutor(max_workers=1, thread_name_prefix="perception") if background else None
        )
        self._in_flight: tuple[float, Future[PerceivedWorld]] | None = None

    def __call__(self, t_s: float) -> np.ndarray:
        if self._in_flight is not None and self._in_flight[1].done():
            frame_t, future = self._in_flight
            self._in_flight = None
            self._track(future.result(), frame_t)
        frame_t = self._due_frame_s(float(t_s))
        if frame_t is not None and self._in_flight is None:
            self._last_frame_t = frame_t
            if self._worker is None:
                self._track(self._perceive(frame_t), frame_t)
            else:
                self._in_flight = (frame_t, self._worker.submit(self._perceive, frame_t))
        out = self.base_m.copy()
        tracks = {tr.name: tr for tr in self.tracker.tracks}
        for i, obstacle in enumerate(self.world.obstacles):
            track = tracks.get(obstacle.name)
            if track is not None:
                out[i] = track.predict_m(float(t_s), self.tracker.config.window)
        return out

    def close(self) -> None:
        """Stop the worker thread (a frame being perceived is finished and dropped); harmless twice."""
        if self._worker is not None:
            self._worker.shutdown(wait=True, cancel_futures=True)
        self._in_flight = None

    def _due_frame_s(self, t_s: float) -> float | None:
        """The time of the frame due at ``t_s`` (on the frame period's grid), or None when none is due."""
        last = self._last_frame_t
        if last is None:
            return t_s
        if t_s < last + self.frame_period_s:
            return None
        return last + self.frame_period_s * math.floor((t_s - last) / self.frame_period_s)

    def _perceive(self, frame_t: float) -> PerceivedWorld:
        return perceive_world(
            self.frames(frame_t), self.camera, self.reader, self.retriever, self.arena, self.config
        )

    def _track(self, seen: PerceivedWorld, frame_t: float) -> None:
        self.tracker.update(seen, frame_t)
        self.frames_perceived += 1

    def velocities_m_s(self, t_s: float) -> np.ndarray:
        """(O, 2) velocities of the centres :meth:`__call__` gives at ``t_s``: each track's fitted velocity
        (zero for an obstacle without a track, which stays where ``world`` has it; call after ``self(t_s)``)."""
        out = np.zeros_like(self.base_m)
        velocities = self.tracker.velocities_m_s()
        for i, obstacle in enumerate(self.world.obstacles):
            if obstacle.name in velocities:
                out[i] = velocities[obstacle.name]
        return out
