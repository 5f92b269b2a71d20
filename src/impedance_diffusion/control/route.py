"""The leader's route: the waypoints it tracks, their clearance from the obstacles that are not people, re-planning."""

from __future__ import annotations

import numpy as np

from impedance_diffusion.control.apf import WaypointTracker
from impedance_diffusion.world.obstacle_field import ObstacleField


class Route:
    """The waypoints of the global path the leader tracks (replaced as a whole by :meth:`replace`).

    Args:
        path_m: (M, 2) global path, start to goal.
        field_: obstacle geometry (the waypoints' clearance from the obstacles that are not people).
        spacing_m: the path is resampled to waypoints this far apart.
        people: (O,) bool, which obstacles are people (the parameter table's ``soft`` column): a person may
            step into the path, so the path's clearance from where they stood when it was planned bounds nothing.
    """

    def __init__(
        self, path_m: np.ndarray, field_: ObstacleField, spacing_m: float, people: np.ndarray
    ) -> None:
        self.field, self.spacing_m = field_, spacing_m
        self.people = np.asarray(people, bool).reshape(field_.num_obstacles)
        self.replace(path_m)

    def replace(self, path_m: np.ndarray) -> None:
        """Track ``path_m`` from its first waypoint on."""
        self.tracker = WaypointTracker(path_m, self.spacing_m)
        f = self.field
        clearance = f.query(self.tracker.waypoints_m)[0] if f.num_obstacles else np.zeros((1, 0))
        #: (M, O) distance of each waypoint from each obstacle (inf for people).
        self.waypoint_clearance_m = np.where(self.people[None, :], np.inf, clearance)

    @property
    def goal_m(self) -> np.ndarray:
        return self.tracker.goal_m

    @property
    def at_final(self) -> bool:
        return self.tracker.at_final

    @property
    def index(self) -> int:
        return self.tracker.index

    def back_direction(self) -> np.ndarray | None:
        """Unit (2,) vector back along the path at the current waypoint (None on a one-point path)."""
        wp, i = self.tracker.waypoints_m, self.tracker.index
        tangent = wp[min(i + 1, len(wp) - 1)] - wp[max(i - 1, 0)]
        norm = float(np.hypot(tangent[0], tangent[1]))
        return None if norm < 1e-9 else -tangent / norm
