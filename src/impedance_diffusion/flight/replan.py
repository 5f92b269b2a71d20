"""Re-planning the global path around a person who blocks it.

The global plan is drawn once, on the image at the start; a person who then walks onto the way and stays there
(or keeps standing in it) holds the leader in its yield: it hovers, backs off, and never gets past. The
:class:`BlockageMonitor` watches the leader's progress: when it has not come ``min_progress_m`` closer to the
goal for ``blocked_time_s`` while a person is within ``person_radius_m`` of it, the path is blocked. The flight
loop then takes a snapshot of the world the controller flies (every obstacle where it is seen now, people
enlarged by ``person_margin_m`` so the new way keeps its distance; a person seen walking also where the
controller predicts them over the next ``walker_ahead_s``, so that the new way passes behind them, where they
have been, and not ahead of them, where they go), asks the injected :class:`Replanner` for a path from the
leader to the goal on it, and gives the controller the new path. A re-plan that finds no way is
recorded and tried again after another ``blocked_time_s``; at most ``max_replans`` are made in a flight.

The planner is injected (the flight layer plans nothing itself): the mission passes the A* policy on the
snapshot (:func:`impedance_diffusion.planning.scenario_planning.replan_on_snapshot`), which takes milliseconds.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from impedance_diffusion.validation import DictConfigMixin, check_bool, check_int, check_range
from impedance_diffusion.world.scenario import Obstacle, Scenario

__all__ = [
    "AHEAD_SPACING_M",
    "BlockageMonitor",
    "ReplanConfig",
    "ReplanEvent",
    "Replanner",
    "snapshot_world",
]

#: Copies of a walker along their prediction stand at least this far apart in a snapshot, metres.
AHEAD_SPACING_M = 0.1


class Replanner(Protocol):
    """Plans a new global path on a snapshot of the world: ``(world, start_m, goal_m) -> (N, 2)`` metres.

    Raises an :class:`~impedance_diffusion.errors.ImpedanceDiffusionError` when no way is found.
    """

    def __call__(self, world: Scenario, start_m: np.ndarray, goal_m: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class ReplanConfig(DictConfigMixin):
    """When and how the path is re-planned around a blocking person.

    Attributes:
        enabled: re-plan at all (the flight also needs a :class:`Replanner`).
        blocked_time_s: the leader is blocked after this long without progress, seconds.
        min_progress_m: getting this much closer to the goal counts as progress, metres.
        person_radius_m: a person this close to the leader (centre distance) is what blocks it, metres.
        person_margin_m: people are enlarged by this much in the snapshot the new path is planned on, metres.
        max_replans: re-plans per flight at most.
        walker_ahead_s: a walking person also stands, in the snapshot, where they are predicted over this long,
            seconds (0: only where they are now).
    """

    enabled: bool = True
    blocked_time_s: float = 3.0
    min_progress_m: float = 0.2
    person_radius_m: float = 1.5
    person_margin_m: float = 0.3
    max_replans: int = 5
    walker_ahead_s: float = 4.0

    def __post_init__(self) -> None:
        src = "replan"
        check_bool(src, "enabled", self.enabled)
        check_range(src, "blocked_time_s", self.blocked_time_s, 0.1, 60.0)
        check_range(src, "min_progress_m", self.min_progress_m, 0.01, 5.0)
        check_range(src, "person_radius_m", self.person_radius_m, 0.1, 10.0)
        check_range(src, "person_margin_m", self.person_margin_m, 0.0, 2.0)
        check_int(src, "max_replans", self.max_replans, 0, 100)
        check_range(src, "walker_ahead_s", self.walker_ahead_s, 0.0, 10.0)


@dataclass(frozen=True)
class ReplanEvent:
    """One re-plan: when, from where, and what came of it.

    Attributes:
        t_s: flight time of the re-plan, seconds.
        leader_m: (x, y) of the leader then, metres.
        blocker: name of the person nearest the leader.
        ok: a new path was found and flown.
        waypoints: waypoints of the new path (0 when none was found).
        plan_ms: wall-clock time of the planner call, milliseconds.
        reason: why no path was found (None when ``ok``).
    """

    t_s: float
    leader_m: tuple[float, float]
    blocker: str
    ok: bool
    waypoints: int
    plan_ms: float
    reason: str | None = None

    def to_dict(self) -> dict[str, object]:
        return {
            "t_s": round(self.t_s, 3),
            "leader_m": [round(v, 4) for v in self.leader_m],
            "blocker": self.blocker,
            "ok": self.ok,
            "waypoints": self.waypoints,
            "plan_ms": round(self.plan_ms, 2),
            "reason": self.reason,
        }


class BlockageMonitor:
    """Says when the leader is blocked by a person (see the module docstring).

    Args:
        obstacles: the obstacles the controller flies (their order is that of the centres given to
            :meth:`update`).
        people: (O,) bool, which of them are people (the parameter table's ``soft`` column,
            :class:`~impedance_diffusion.control.obstacles.ObstacleTable`).
        goal_m: (2,) goal, metres.
        goal_tolerance_m: a leader this close to the goal is never blocked.
        config: settings.
    """

    def __init__(
        self,
        obstacles: tuple[Obstacle, ...],
        people: np.ndarray,
        goal_m: np.ndarray,
        goal_tolerance_m: float,
        config: ReplanConfig,
    ) -> None:
        self.config = config
        self.goal_m = np.asarray(goal_m, float).reshape(2)
        self.goal_tolerance_m = float(goal_tolerance_m)
        self.people = np.asarray(people, bool).reshape(len(obstacles))
        self.names = tuple(o.name for o in obstacles)
        self.replans = 0
        self._best_m: float | None = None
        self._best_t_s = 0.0

    def update(self, t_s: float, leader_xy_m: np.ndarray, centres_m: np.ndarray) -> str | None:
        """Feed one control step; the name of the blocking person when the path should be re-planned now.

        After it names one, progress is counted afresh from ``t_s`` (the next re-plan comes after another
        ``blocked_time_s`` without progress, whether this one found a way or not).

        Args:
            t_s: flight time, seconds.
            leader_xy_m: (2,) leader position, metres.
            centres_m: (O, 2) obstacle centres now, metres.
        """
        leader = np.asarray(leader_xy_m, float)[:2]
        to_goal = float(np.linalg.norm(leader - self.goal_m))
        if self._best_m is None or to_goal <= self._best_m - self.config.min_progress_m:
            self._best_m, self._best_t_s = to_goal, float(t_s)
            return None
        cfg = self.config
        if (
            not cfg.enabled
            or self.replans >= cfg.max_replans
            or to_goal <= self.goal_tolerance_m
            or t_s - self._best_t_s < cfg.blocked_time_s
            or not self.people.any()
        ):
            return None
        centres = np.asarray(centres_m, float).reshape(-1, 2)
        dist = np.where(self.people, np.linalg.norm(centres - leader, axis=1), np.inf)
        nearest = int(np.argmin(dist))
        if dist[nearest] > cfg.person_radius_m:
            return None
        self.replans += 1
        self._best_m, self._best_t_s = to_goal, float(t_s)
        return self.names[nearest]


def snapshot_world(
    world: Scenario,
    obstacles: tuple[Obstacle, ...],
    people: np.ndarray,
    centres_m: np.ndarray,
    start_m: np.ndarray,
    person_margin_m: float,
    ahead_m: np.ndarray | None = None,
) -> Scenario:
    """``world`` frozen now: every obstacle standing at its current centre, people enlarged, start at the leader.

    Args:
        world: the scenario flown (arena, goal and swarm are kept).
        obstacles: the obstacles the controller flies.
        people: (O,) bool, which of them are people (as :class:`BlockageMonitor`'s).
        centres_m: (O, 2) their centres now, metres.
        start_m: (2,) the leader's position, metres (the new path's start).
        person_margin_m: added to every person's radius, metres.
        ahead_m: (T, O, 2) where each obstacle is predicted at T later times, metres, or None; a person
            predicted at least ``AHEAD_SPACING_M`` from their last copy also stands there (an enlarged copy
            named ``{name}_ahead_{k}``, after every obstacle), each copy at least that far from the one before.
    """
    centres = np.asarray(centres_m, float).reshape(-1, 2)
    frozen, copies = [], []
    for o, (obstacle, is_person, (x, y)) in enumerate(
        zip(obstacles, np.asarray(people, bool), centres, strict=True)
    ):
        moved = replace(obstacle, x_m=float(x), y_m=float(y), motion=None)
        if is_person:
            moved = replace(moved, radius_m=obstacle.radius_m + person_margin_m)
            if ahead_m is not None:
                copies.extend(_copies_ahead(moved, np.asarray(ahead_m, float)[:, o]))
        frozen.append(moved)
    frozen.extend(copies)
    start = np.asarray(start_m, float).reshape(2)
    return replace(world, obstacles=tuple(frozen), start_m=(float(start[0]), float(start[1])))


def _copies_ahead(person: Obstacle, track_m: np.ndarray) -> list[Obstacle]:
    """Copies of ``person`` (already enlarged, at its centre now) along its (T, 2) predicted centres."""
    copies, last = [], np.array([person.x_m, person.y_m])
    for xy in track_m.reshape(-1, 2):
        if np.hypot(*(xy - last)) >= AHEAD_SPACING_M:
            copies.append(
                replace(person, name=f"{person.name}_ahead_{len(copies)}", x_m=float(xy[0]), y_m=float(xy[1]))
            )
            last = xy
    return copies
