"""The scenario model: an arena, its obstacles (possibly moving), a start, a goal and the swarm settings.

All coordinates are metres on the floor plane: ``x`` to the right, ``y`` up (as seen in the top view), ``z`` up
from the floor. Angles are radians, counter-clockwise from +x.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from impedance_diffusion.errors import field_error
from impedance_diffusion.world.geometry import Disc, OrientedBox, Primitive, union_signed_distance_m

#: The paper's five obstacle classes, ``wall`` for the structure of indoor floor plans, and ``unknown`` for
#: anything perception found on the floor but could not name (an oriented box footprint).
OBSTACLE_KINDS: tuple[str, ...] = ("cylinder", "chair", "trolley", "gate", "human", "wall", "unknown")
#: Classes the paper calls soft (compliant interaction); all others are hard.
SOFT_KINDS: frozenset[str] = frozenset({"human"})
#: Classes a global plan keeps the person margin from (:mod:`impedance_diffusion.planning.person_margin`):
#: people, and anything perception could not name, since it may be one; the controller gives both the soft
#: parameters (``unknown`` flies with the most cautious set, which is soft).
PERSON_MARGIN_KINDS: frozenset[str] = frozenset({"human", "unknown"})
#: Fastest walking speed of a moving obstacle (a brisk walk is about 1.5 m/s).
MAX_MOTION_SPEED_M_S = 5.0

DEFAULT_SIZES_M: dict[str, dict[str, float]] = {
    "cylinder": {"radius_m": 0.10, "height_m": 2.0},
    "chair": {"length_m": 0.45, "width_m": 0.45, "height_m": 0.9},
    "trolley": {"length_m": 0.80, "width_m": 0.50, "height_m": 1.0},
    "gate": {"opening_m": 0.80, "post_radius_m": 0.05, "height_m": 1.6},
    "human": {"radius_m": 0.25, "height_m": 1.75},
    "wall": {"length_m": 1.0, "width_m": 0.10, "height_m": 2.5},
    "unknown": {"length_m": 0.5, "width_m": 0.5, "height_m": 2.0},
}


MAX_ARENA_SIDE_M = 1000.0
"""Largest arena side accepted, metres (bounds every grid, image and video made of the arena)."""
MIN_ARENA_SIDE_M = 0.5
"""Smallest arena side a camera may give, metres (a drone of 0.1 m with its 0.05 m wall margins, and room)."""


@dataclass(frozen=True)
class Arena:
    """A rectangular floor ``[0, width_m] x [0, height_m]`` with the swarm flying at ``altitude_m``."""

    width_m: float = 3.5
    height_m: float = 3.5
    altitude_m: float = 1.0

    def contains(self, points_m: np.ndarray, margin_m: float = 0.0) -> np.ndarray:
        """Boolean (N,) whether each point (N, 2) lies inside the arena shrunk by ``margin_m``."""
        p = np.asarray(points_m, dtype=float).reshape(-1, 2)
        return (
            (p[:, 0] >= margin_m)
            & (p[:, 0] <= self.width_m - margin_m)
            & (p[:, 1] >= margin_m)
            & (p[:, 1] <= self.height_m - margin_m)
        )


@dataclass(frozen=True)
class Motion:
    """Piecewise-linear motion from the obstacle's own position through ``waypoints_m``.

    The path is cut into legs: origin -> waypoint 1 -> ... -> last waypoint (-> origin again when ``loop``).
    Leg ``i`` is walked at ``leg_speeds_m_s[i]`` (``speed_m_s`` when None) and followed by a stop of
    ``pauses_s[i]`` plus a random extra stop drawn uniformly in ``[0, random_pause_max_s]`` from
    ``random_pause_seed`` (drawn once per leg: every lap repeats the same schedule, so the position is a pure
    function of time). ``loop`` repeats the schedule; otherwise the obstacle stops at the last waypoint.

    Attributes:
        waypoints_m: points (x, y) visited after the obstacle's own position, metres.
        speed_m_s: walking speed of every leg without its own speed.
        loop: return to the start and repeat.
        leg_speeds_m_s: one speed per leg (len(waypoints_m), plus one when ``loop``), or None.
        pauses_s: one stop per leg, at its end, seconds, or None.
        random_pause_max_s: largest random extra stop at each leg's end, seconds (0: none).
        random_pause_seed: seed of the random stops.
    """

    waypoints_m: tuple[tuple[float, float], ...]
    speed_m_s: float
    loop: bool = True
    leg_speeds_m_s: tuple[float, ...] | None = None
    pauses_s: tuple[float, ...] | None = None
    random_pause_max_s: float = 0.0
    random_pause_seed: int = 0

    def __post_init__(self) -> None:
        legs = self.num_legs
        for name in ("leg_speeds_m_s", "pauses_s"):
            value = getattr(self, name)
            if value is None:
                continue
            value = tuple(float(v) for v in value)
            object.__setattr__(self, name, value)
            if len(value) != legs:
                raise field_error("Motion", name, list(value), f"expected one value per leg ({legs} legs)")
            if name == "leg_speeds_m_s":
                ok, reason = (
                    all(0 < v <= MAX_MOTION_SPEED_M_S for v in value),
                    f"each > 0, <= {MAX_MOTION_SPEED_M_S:g}",
                )
            else:
                ok, reason = all(math.isfinite(v) and v >= 0 for v in value), "each finite, >= 0"
            if not ok:
                raise field_error("Motion", name, list(value), reason)
        if not math.isfinite(self.random_pause_max_s) or self.random_pause_max_s < 0:
            raise field_error("Motion", "random_pause_max_s", self.random_pause_max_s, "must be finite, >= 0")

    @property
    def num_legs(self) -> int:
        """Legs of the path: one per waypoint, plus the way back when ``loop``."""
        return len(self.waypoints_m) + (1 if self.loop else 0)

    def schedule(self, origin_m: tuple[float, float]) -> tuple[np.ndarray, np.ndarray, float | None]:
        """The motion as keyframes: (K,) times, (K, 2) positions, and the period (None without ``loop``).

        The position at any time is the linear interpolation between keyframes (a stop is two keyframes at
        the same place); a looping motion repeats with the period (None also when it never moves).
        """
        points = np.array((origin_m, *self.waypoints_m), dtype=float)
        if self.loop:
            points = np.vstack([points, points[:1]])
        legs = len(points) - 1
        speeds = self.leg_speeds_m_s or (self.speed_m_s,) * legs
        pauses = np.array(self.pauses_s or (0.0,) * legs, dtype=float)
        if self.random_pause_max_s > 0:
            rng = np.random.default_rng(self.random_pause_seed)
            pauses = pauses + rng.uniform(0.0, self.random_pause_max_s, legs)
        times, keys = [0.0], [points[0]]
        for i in range(legs):
            length = float(np.hypot(*(points[i + 1] - points[i])))
            speed = float(speeds[i])
            times.append(times[-1] + (length / speed if speed > 0 else 0.0))
            keys.append(points[i + 1])
            if pauses[i] > 0:
                times.append(times[-1] + float(pauses[i]))
                keys.append(points[i + 1])
        t = np.array(times)
        moving = self.speed_m_s > 0 and t[-1] > 0
        return t, np.array(keys), (float(t[-1]) if self.loop and moving else None)

    def position_at(self, origin_m: tuple[float, float], t_s: float) -> tuple[float, float]:
        """Position (x, y) in metres at time ``t_s`` for a motion starting at ``origin_m``."""
        times, keys, period = self.schedule(origin_m)
        x, y = schedule_position(times, keys, period, t_s)
        return float(x), float(y)


def schedule_position(
    times_s: np.ndarray, points_m: np.ndarray, period_s: float | None, t_s: float
) -> tuple[float, float]:
    """Position on a keyframe schedule of :meth:`Motion.schedule` at time ``t_s`` (metres)."""
    t = max(float(t_s), 0.0)
    if period_s is not None and period_s > 0:
        t = t % period_s
    return float(np.interp(t, times_s, points_m[:, 0])), float(np.interp(t, times_s, points_m[:, 1]))


@dataclass(frozen=True)
class Obstacle:
    """One obstacle; which size fields matter depends on ``kind``.

    Attributes:
        name: unique name within the scenario.
        kind: one of :data:`OBSTACLE_KINDS`.
        x_m, y_m: centre at time 0.
        yaw_rad: orientation (boxes, gates: the gate's posts lie along the local y axis, the swarm flies
            through along local x).
        radius_m: cylinder and human radius.
        length_m, width_m: full extents of chairs, trolleys, walls and unknown obstacles along local x and y.
        opening_m: clear width between a gate's posts.
        post_radius_m: radius of a gate's posts.
        height_m: physical height (a gate's top bar is at this height, above flight altitude).
        color_rgb: optional fixed colour; the renderer picks one per class otherwise.
        motion: optional motion (walking humans).
    """

    name: str
    kind: str
    x_m: float
    y_m: float
    yaw_rad: float = 0.0
    radius_m: float = 0.0
    length_m: float = 0.0
    width_m: float = 0.0
    opening_m: float = 0.0
    post_radius_m: float = 0.0
    height_m: float = 0.0
    color_rgb: tuple[int, int, int] | None = None
    motion: Motion | None = None

    @property
    def is_soft(self) -> bool:
        return self.kind in SOFT_KINDS

    @property
    def keeps_person_margin(self) -> bool:
        """Whether a plan keeps the person margin from it (a person, or an unrecognised obstacle)."""
        return self.kind in PERSON_MARGIN_KINDS

    def position_at(self, t_s: float = 0.0) -> tuple[float, float]:
        """Centre (x, y) in metres at time ``t_s``."""
        if self.motion is None:
            return self.x_m, self.y_m
        return self.motion.position_at((self.x_m, self.y_m), t_s)

    def gate_post_centres_m(self, t_s: float = 0.0) -> np.ndarray:
        """(2, 2) centres of a gate's two posts."""
        x, y = self.position_at(t_s)
        offset = self.opening_m / 2 + self.post_radius_m
        nx, ny = -math.sin(self.yaw_rad), math.cos(self.yaw_rad)
        return np.array([[x + offset * nx, y + offset * ny], [x - offset * nx, y - offset * ny]])

    def footprint(self, t_s: float = 0.0) -> tuple[Primitive, ...]:
        """The primitives that block flight at altitude, at time ``t_s``."""
        x, y = self.position_at(t_s)
        if self.kind in ("cylinder", "human"):
            return (Disc(x, y, self.radius_m),)
        if self.kind in ("chair", "trolley", "wall", "unknown"):
            return (OrientedBox(x, y, self.length_m / 2, self.width_m / 2, self.yaw_rad),)
        if self.kind == "gate":
            return tuple(
                Disc(float(px), float(py), self.post_radius_m) for px, py in self.gate_post_centres_m(t_s)
            )
        raise ValueError(f"unknown obstacle kind {self.kind!r}")

    def signed_distance_m(self, points_m: np.ndarray, t_s: float = 0.0) -> np.ndarray:
        """Signed distance (N,) from points (N, 2) to this obstacle's footprint at time ``t_s``."""
        return union_signed_distance_m(self.footprint(t_s), points_m)

    def bounding_radius_m(self) -> float:
        """Radius of a disc about the centre that contains the whole footprint."""
        if self.kind in ("cylinder", "human"):
            return self.radius_m
        if self.kind == "gate":
            return self.opening_m / 2 + 2 * self.post_radius_m
        return math.hypot(self.length_m, self.width_m) / 2


@dataclass(frozen=True)
class SwarmSettings:
    """Swarm composition: one leader plus ``num_followers`` followers on a circle around it.

    ``formation_angles_deg`` gives each follower's angle theta_j (world frame, degrees); by default they are
    spread evenly, leaving the leader's +x side free: theta_j = 360 (j + 1) / (N + 1). ``spawn_radius_m`` is
    the radius of the circle the followers start on (None: the formation radius of the first control step).
    """

    num_followers: int = 2
    formation_angles_deg: tuple[float, ...] | None = None
    spawn_radius_m: float | None = None

    def angles_rad(self) -> np.ndarray:
        """(num_followers,) follower angles theta_j in radians."""
        if self.formation_angles_deg is not None:
            return np.deg2rad(np.asarray(self.formation_angles_deg, dtype=float))
        n = self.num_followers
        return 2 * np.pi * (np.arange(n) + 1) / (n + 1)


@dataclass(frozen=True)
class Scenario:
    """An arena, its obstacles, the mission (start and goal, metres) and the swarm."""

    name: str
    arena: Arena
    obstacles: tuple[Obstacle, ...]
    start_m: tuple[float, float]
    goal_m: tuple[float, float]
    swarm: SwarmSettings = field(default_factory=SwarmSettings)
    description: str = ""

    @property
    def is_dynamic(self) -> bool:
        return any(o.motion is not None for o in self.obstacles)

    def footprint(self, t_s: float = 0.0) -> tuple[Primitive, ...]:
        """Every obstacle's primitives at time ``t_s``."""
        return tuple(p for o in self.obstacles for p in o.footprint(t_s))

    def clearance_m(self, points_m: np.ndarray, t_s: float = 0.0) -> np.ndarray:
        """Signed distance (N,) from points (N, 2) to the nearest obstacle surface at ``t_s`` (+inf if none)."""
        return union_signed_distance_m(self.footprint(t_s), points_m)

    def clearance_fn(self, t_s: float = 0.0):
        """A callable ``points_m (N, 2) -> (N,)`` for the path metrics."""
        prims = self.footprint(t_s)
        return lambda points_m: union_signed_distance_m(prims, points_m)
