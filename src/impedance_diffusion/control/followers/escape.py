"""Followers out of local minima: a grid path around obstacles for a follower whose way to its slot is blocked.

Beyond the paper. A follower's target is its formation slot moved by the drone--obstacle impedance, then kept
clear of obstacles and of the leader by half-plane projections
(:func:`~impedance_diffusion.control.obstacle_impedance.keep_clear`,
:func:`~impedance_diffusion.control.formation.enforce_separation`). When the slot lies behind an obstacle (a
trolley's corner, a gate post, the leader parked at the goal), the projections bring the target back next to
the follower and it stands still: a local minimum of the potential.

:class:`FollowerEscape` watches for that: a follower whose final target lies more than :data:`BLOCKED_M` from its
wanted target and less than :data:`STUCK_M` from the follower itself (the projections hold it where it is) for
:data:`BLOCKED_STEPS` control steps is *escaping*. A follower whose projected target still lies well ahead of it
is on its way, however far that is from the target it wanted: escaping it onto a short carrot would only slow
it down (a carrot of 0.15 m caps a follower at about 0.3 m/s, the drone's tracking lag being about 0.5 m at
1 m/s). Its wanted target is then replaced by a point
:data:`CARROT_M` along the shortest 8-connected grid path (cells of :data:`CELL_M`) from the follower to the wanted
target, around every obstacle footprint grown by :data:`HARD_MARGIN_M` (impassable) and, at a cost of
:data:`BAND_COST` per cell, through the band out to :data:`INFLATE_M` (so a follower held in that band finds its way
out of it, and the path keeps the clearance wherever there is room), around the leader and around the other
followers (discs of :data:`FOLLOWER_RADIUS_M`: two followers blocked on each other's way, at a gap or at the
goal, would otherwise plan through each other and hold each other there) and around gaps the targets'
clearance projection would not let it through (cells closer than :data:`GAP_MARGIN_M` to an obstacle, except
within :data:`EXIT_RADIUS_M` of the follower, so one held in the band can leave it); where those leave no path, the
path ignores the other followers, then the gaps; the safety
projections still have the last word. The carrot is short (about the clearance), as those projections keep
the target on the follower's side of each obstacle's tangent line, which a long step around a small obstacle
would cross. Escaping ends when the follower is within :data:`RELEASE_M` of its wanted
target, after :data:`MAX_ESCAPE_S`, or when no path exists (the slot is unreachable: the follower holds).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from impedance_diffusion.validation import check_bool, check_fields
from impedance_diffusion.world.grid_search import least_cost_route_rc
from impedance_diffusion.world.obstacle_field import ObstacleField
from impedance_diffusion.world.polyline import cumulative_length
from impedance_diffusion.world.scenario import Arena

#: Grid cell size of the escape paths (m).
CELL_M = 0.05
#: Cells closer than this to an obstacle cost :data:`BAND_COST` (a little over the targets' clearance), m.
INFLATE_M = 0.19
#: Cells closer than this to an obstacle are impassable (m).
HARD_MARGIN_M = 0.08
#: Cells closer than this are avoided too where a path exists without them (about the targets' clearance: a
#: gap narrower than twice that holds a follower), m.
GAP_MARGIN_M = 0.14
#: ... except within this distance of the follower (m).
EXIT_RADIUS_M = 0.20
#: Cost of a cell in the band, relative to 1 for a free cell.
BAND_COST = 20.0
#: The leader blocks a disc of this radius around its position (m).
LEADER_RADIUS_M = 0.25
#: Every other follower blocks a disc of this radius around its position (m).
FOLLOWER_RADIUS_M = 0.20
#: A final target this far from the wanted one counts as blocked ... (m)
BLOCKED_M = 0.10
#: ... when it is also closer than this to the follower (m).
STUCK_M = 0.35
#: Consecutive blocked steps before the follower starts escaping.
BLOCKED_STEPS = 8
#: The escaping follower's target lies this far along its grid path (m).
CARROT_M = 0.15
#: Escaping ends within this distance of the wanted target (m).
RELEASE_M = 0.20
#: The grid path is recomputed every this many steps while escaping.
REPLAN_STEPS = 4
#: Escaping ends after this long (it starts again if still blocked), s.
MAX_ESCAPE_S = 8.0


@dataclass(frozen=True)
class EscapeConfig:
    """Settings of :class:`FollowerEscape` (its grid and thresholds are the module constants above).

    Attributes:
        enabled: False turns the escape off (the followers then only see the projections); default True.
    """

    enabled: bool = True

    def __post_init__(self) -> None:
        check_fields(self, check_bool, ("enabled",))


class FollowerEscape:
    """Per-follower blocked counters and escape paths (see the module docstring).

    Args:
        num_followers: F.
        field_: obstacle geometry.
        arena: the floor the grid covers.
        config: settings.
        dt_s: control period.
        extra_margin_m: (O,) optional distance each obstacle's margins grow by while it stands still, m (a
            person's protective separation over the targets' clearance, which the projections keep from it).
    """

    def __init__(
        self,
        num_followers: int,
        field_: ObstacleField,
        arena: Arena,
        config: EscapeConfig,
        dt_s: float,
        extra_margin_m: np.ndarray | None = None,
    ) -> None:
        self.config = config
        self.extra_margin_m = (
            np.zeros(field_.num_obstacles)
            if extra_margin_m is None
            else np.asarray(extra_margin_m, float).reshape(field_.num_obstacles)
        )
        self.field = field_
        self.dt_s = float(dt_s)
        c = CELL_M
        self.shape = (max(1, int(np.ceil(arena.height_m / c))), max(1, int(np.ceil(arena.width_m / c))))
        rows, cols = np.indices(self.shape)
        self._cells_xy = np.stack([(cols.ravel() + 0.5) * c, (rows.ravel() + 0.5) * c], axis=1)  # (H*W, 2)
        self._static_costs: np.ndarray | None = None
        self._narrow: np.ndarray = np.zeros(self.shape, bool)  # (H, W) cells closer than gap_margin_m
        self.blocked_count = np.zeros(num_followers, int)
        self.escaping = np.zeros(num_followers, bool)
        self._since = np.zeros(num_followers, int)
        self._carrot = np.zeros((num_followers, 2))
        self.escapes_started = 0

    def reset(self) -> None:
        self.blocked_count[:] = 0
        self.escaping[:] = False
        self._since[:] = 0
        self.escapes_started = 0

    def _occupancy(
        self, centres: np.ndarray, leader_xy: np.ndarray, walking: np.ndarray | None = None
    ) -> np.ndarray:
        """(H, W) cell costs: 1 free, ``band_cost`` near obstacles, inf inside them and at the leader."""
        if self.field.num_obstacles == 0:
            costs = np.ones(self.shape)
        elif not self.field.is_dynamic and self._static_costs is not None:
            costs = self._static_costs.copy()
        else:
            extra = self.extra_margin_m if walking is None else np.where(walking, 0.0, self.extra_margin_m)
            dist = self.field.query(self._cells_xy, centres)[0] - extra[None, :]
            dist = dist.min(axis=1).reshape(self.shape)
            costs = np.where(dist < INFLATE_M, BAND_COST, 1.0)
            costs[dist < HARD_MARGIN_M] = np.inf
            self._narrow = dist < GAP_MARGIN_M
            if not self.field.is_dynamic:
                self._static_costs = costs.copy()
        near_leader = np.hypot(*(self._cells_xy - leader_xy[None, :2]).T) < LEADER_RADIUS_M
        costs[near_leader.reshape(self.shape)] = np.inf
        return costs

    def _avoided(self, x: np.ndarray, j: int, near: np.ndarray | None) -> list[np.ndarray]:
        """(H, W) masks of the cells follower ``j`` avoids, tried in turn: narrow gaps and the other followers,
        narrow gaps only, nothing."""
        narrow = self._narrow
        if narrow.any():
            exit_zone = np.hypot(*(self._cells_xy - x[j]).T) < EXIT_RADIUS_M
            narrow = narrow & ~exit_zone.reshape(self.shape)
        tries = [narrow]
        if near is not None:
            others = near[:, np.arange(x.shape[0]) != j].any(axis=1).reshape(self.shape)
            tries.insert(0, narrow | others)
        if narrow.any():
            tries.append(np.zeros(self.shape, bool))
        return tries

    def _near_followers(self, followers_xy_m: np.ndarray) -> np.ndarray | None:
        """(H*W, F) bool: cell within ``follower_radius_m`` of each follower (None: off or one follower)."""
        if FOLLOWER_RADIUS_M <= 0.0 or followers_xy_m.shape[0] < 2:
            return None
        diff = self._cells_xy[:, None, :] - followers_xy_m[None, :, :2]
        return np.hypot(diff[..., 0], diff[..., 1]) < FOLLOWER_RADIUS_M

    def _cell(self, xy: np.ndarray) -> tuple[int, int]:
        c = CELL_M
        col = int(np.clip(xy[0] // c, 0, self.shape[1] - 1))
        row = int(np.clip(xy[1] // c, 0, self.shape[0] - 1))
        return row, col

    def _path_point(self, grid: np.ndarray, start_xy: np.ndarray, goal_xy: np.ndarray) -> np.ndarray | None:
        """The point ``carrot_m`` along the grid path from ``start_xy`` to ``goal_xy`` (None: no path)."""
        costs = grid.copy()
        start, goal = self._cell(start_xy), self._cell(goal_xy)
        costs[start] = 1.0  # the follower stands where it is; the goal may lie in a blocked cell
        route = least_cost_route_rc(costs, goal, start)
        if route is None:
            return None
        xy = (route[::-1, ::-1] + 0.5) * CELL_M  # (P, 2) cell centres from the follower
        steps = cumulative_length(xy)
        k = int(np.searchsorted(steps, CARROT_M))
        return goal_xy.copy() if k >= len(xy) else xy[k]

    def update(
        self,
        wanted_xy_m: np.ndarray,
        final_xy_m: np.ndarray,
        followers_xy_m: np.ndarray,
        centres: np.ndarray,
        leader_xy_m: np.ndarray,
        walking: np.ndarray | None = None,
    ) -> np.ndarray | None:
        """Record one step; return (F, 2) replacement wanted targets, or None when nobody escapes.

        Args:
            wanted_xy_m: (F, 2) targets before the safety projections.
            final_xy_m: (F, 2) targets after them.
            followers_xy_m: (F, 2) measured follower positions.
            centres: (O, 2) obstacle centres now.
            leader_xy_m: (2,) measured leader position.
            walking: (O,) bool, the obstacles walking now (their ``extra_margin_m`` is not added).
        """
        cfg = self.config
        if not cfg.enabled:
            return None
        wanted = np.asarray(wanted_xy_m, float)[:, :2]
        x = np.asarray(followers_xy_m, float)[:, :2]
        final = np.asarray(final_xy_m, float)[:, :2]
        blocked_now = np.hypot(*(final - wanted).T) > BLOCKED_M
        if STUCK_M > 0.0:
            blocked_now &= np.hypot(*(final - x).T) < STUCK_M
        self.blocked_count = np.where(blocked_now, self.blocked_count + 1, 0)
        release = np.hypot(*(x - wanted).T) < RELEASE_M
        expired = self._since * self.dt_s >= MAX_ESCAPE_S
        self.escaping &= ~(release | expired)
        start = ~self.escaping & (self.blocked_count >= BLOCKED_STEPS) & ~release
        self.escapes_started += int(start.sum())
        self._since = np.where(start, 0, self._since)
        self.escaping |= start
        if not self.escaping.any():
            return None
        replan = self.escaping & ((self._since % REPLAN_STEPS == 0) | start)
        if replan.any():
            grid = self._occupancy(np.asarray(centres, float), np.asarray(leader_xy_m, float), walking)
            near = self._near_followers(x)
            for j in np.flatnonzero(replan):
                point = None
                for blocked in self._avoided(x, j, near):
                    point = self._path_point(np.where(blocked, np.inf, grid), x[j], wanted[j])
                    if point is not None:
                        break
                if point is None:
                    self.escaping[j] = False
                else:
                    self._carrot[j] = point
        self._since = np.where(self.escaping, self._since + 1, 0)
        out = wanted.copy()
        out[self.escaping] = self._carrot[self.escaping]
        return out
