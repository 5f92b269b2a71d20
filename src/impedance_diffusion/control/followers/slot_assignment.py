"""Slots for the whole swarm at the goal: free slots, assigned to the followers jointly.

Beyond the paper. While the leader flies, each follower aims at its own slot on the formation circle, moved by
the drone--obstacle impedance. At the goal that is not enough for a large swarm: with 8 or 16 followers
several slots lie behind poles, inside an obstacle's clearance band (where the safety projections never let a
follower reach them) or on top of each other once deflected, and the followers, having come round the
obstacles on different sides, would have to cross each other to reach the slots of their own angle.

:class:`SlotAssignment` fixes the slots once, when the leader first reaches the goal (:meth:`latch`):

1. each slot is its circle point around the goal moved by the impedance at rest (:func:`rest_deflection_m`:
   the paper's ``u`` with ``delta' = delta'' = 0``), i.e. where the formation itself would put it;
2. slots closer than ``Clearances.slot_m`` to an obstacle surface, ``Clearances.wall_m`` to a wall,
   :data:`LEADER_CLEARANCE_M` to the goal (the leader parks there) or :data:`SPACING_M` to a slot kept before them move
   to the nearest grid point that is none of these and that a follower can reach from the goal area on the
   grid (:func:`free_slots`);
3. the followers are assigned to the slots by the Hungarian method on the squared grid path length from each
   follower to each slot (:func:`assign_slots`; squared: long detours of a few cost more than short ones of
   many, which also keeps the followers' ways from crossing).

While followers are still on their way, the assignment is computed again every ``reassign_s`` from their
positions now (:meth:`update`) and taken when it lowers the total cost by at least :data:`SWITCH_GAIN`: a follower
that arrives last, on the far side of a ring of followers already in place, would otherwise have to cross
the ring to the slot left over for it, where the followers in its way shift one slot along instead.

From then on the controller aims each follower at its assigned slot, fixed in the world frame, and reports it
as the follower's slot (the formation circle point plus an offset), so the success rule measures the slot the
follower was sent to. In scenes with people walking, a slot fixed at the leader's arrival must stay free of
them: every point within ``Clearances.lane_m`` of a known walker's lane (the footprint swept along the line
it walks, from the tracked history: :class:`~impedance_diffusion.control.people.tracks.ObstacleTracks`) is not free
either.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from impedance_diffusion.control.clearances import Clearances
from impedance_diffusion.validation import check_bool, check_fields, check_non_negative
from impedance_diffusion.world.grid_search import cost_to_reach
from impedance_diffusion.world.obstacle_field import ObstacleField
from impedance_diffusion.world.scenario import Arena

#: Assignment cost of a slot no grid path reaches (squared metres; larger than any real path).
UNREACHABLE_COST_M2 = 1e6


#: A goal slot keeps this far from the goal, where the leader parks (above the drones' separation), m.
LEADER_CLEARANCE_M = 0.36
#: ... and this far from every other slot (m).
SPACING_M = 0.25
#: Grid of the candidate spots and of the path lengths (m).
CELL_M = 0.025
#: Grid cells closer than this to an obstacle are impassable for the path lengths (about the targets'
#: clearance: a gap narrower than twice that holds a follower), except within :data:`EXIT_RADIUS_M` of a
#: follower, down to :data:`EXIT_MARGIN_M` (a follower in the band can leave it), m.
PATH_MARGIN_M = 0.15
#: See :data:`PATH_MARGIN_M` (m).
EXIT_RADIUS_M = 0.20
#: See :data:`PATH_MARGIN_M` (m).
EXIT_MARGIN_M = 0.08
#: A new assignment is taken when its cost is below this fraction of the current one's.
SWITCH_GAIN = 0.9
#: A follower this close to its slot is in place (no reassignment is needed for it), m.
SETTLED_M = 0.15


@dataclass(frozen=True)
class SlotAssignmentConfig:
    """Settings of :class:`SlotAssignment` (its clearances are in
    :class:`~impedance_diffusion.control.clearances.Clearances`; its grid is the module constants above).

    Attributes:
        enabled: False keeps every follower on its own impedance-moved slot at the goal; default True.
        reassign_s: the assignment is recomputed this often while a follower is away from its slot, s
            (0 = once); default 1.0.
    """

    enabled: bool = True
    reassign_s: float = 1.0

    def __post_init__(self) -> None:
        check_bool("SlotAssignmentConfig", "enabled", self.enabled)
        check_fields(self, check_non_negative, ("reassign_s",))


def rest_deflection_m(
    dist_m: np.ndarray,
    normal: np.ndarray,
    deflection_radius_m: np.ndarray,
    mass_kg: np.ndarray,
    stiffness_n_per_m: np.ndarray,
    horizon_s: float,
    cap_at_penetration: bool = True,
) -> np.ndarray:
    """(F, 2) drone--obstacle impedance displacement of points at rest (``delta' = delta'' = 0``).

    Args:
        dist_m: (F, O) surface distances of the points.
        normal: (F, O, 2) outward normals there.
        deflection_radius_m, mass_kg, stiffness_n_per_m: (O,) or (1, O) per obstacle.
        horizon_s: ``h`` of ``u = 0.5 F_n / m h^2`` in seconds.
        cap_at_penetration: limit each pair's displacement to its penetration.
    """
    d_def = np.asarray(deflection_radius_m, float).reshape(1, -1)
    delta = np.where(dist_m < d_def, d_def - dist_m, 0.0)
    k = np.asarray(stiffness_n_per_m, float).reshape(1, -1)
    m = np.asarray(mass_kg, float).reshape(1, -1)
    magnitude = 0.5 * k * delta / m * horizon_s**2
    if cap_at_penetration:
        magnitude = np.minimum(magnitude, delta)
    return (magnitude[..., None] * normal).sum(axis=1)


class SlotGrid:
    """Cell centres of the arena and their distance to the nearest obstacle surface, wall and walker's lane.

    Args:
        field_: obstacle geometry.
        centres: (O, 2) obstacle centres.
        arena: the floor the grid covers.
        cell_m: cell size.
        lane_distance_m: maps (S, 2) points to their (S,) distance from the nearest known walker's lane
            (None: no lane is known).
        extra_margin_m: (O,) optional distance by which each obstacle counts as larger, m (a person's
            protective separation over the targets' clearance).
    """

    def __init__(
        self,
        field_: ObstacleField,
        centres: np.ndarray,
        arena: Arena,
        cell_m: float,
        lane_distance_m: Callable[[np.ndarray], np.ndarray] | None = None,
        extra_margin_m: np.ndarray | None = None,
    ) -> None:
        self.cell_m = cell_m
        self.shape = (
            max(1, int(np.ceil(arena.height_m / cell_m))),
            max(1, int(np.ceil(arena.width_m / cell_m))),
        )
        rows, cols = np.indices(self.shape)
        self.xy = np.stack([(cols.ravel() + 0.5) * cell_m, (rows.ravel() + 0.5) * cell_m], axis=1)  # (H*W, 2)
        if field_.num_obstacles:
            dist = field_.query(self.xy, np.asarray(centres, float))[0]
            if extra_margin_m is not None:
                dist = dist - np.asarray(extra_margin_m, float).reshape(1, -1)
            self.obstacle_m = dist.min(axis=1)
        else:
            self.obstacle_m = np.full(self.xy.shape[0], np.inf)
        x, y = self.xy.T
        self.wall_m = np.minimum.reduce([x, arena.width_m - x, y, arena.height_m - y])
        self.lane_m = (
            np.full(self.xy.shape[0], np.inf) if lane_distance_m is None else lane_distance_m(self.xy)
        )

    def index(self, xy: np.ndarray) -> np.ndarray:
        """(K,) flat cell index of (K, 2) points (clipped into the grid)."""
        p = np.asarray(xy, float).reshape(-1, 2)
        col = np.clip((p[:, 0] // self.cell_m).astype(int), 0, self.shape[1] - 1)
        row = np.clip((p[:, 1] // self.cell_m).astype(int), 0, self.shape[0] - 1)
        return row * self.shape[1] + col

    def path_lengths_m(self, source_xy: np.ndarray, passable: np.ndarray) -> np.ndarray:
        """(H*W,) 8-connected grid path length from ``source_xy`` over the ``passable`` cells (inf: none)."""
        costs = np.where(passable, 1.0, np.inf).reshape(self.shape)
        start = np.unravel_index(int(self.index(source_xy)[0]), self.shape)
        costs[start] = 1.0
        return cost_to_reach(costs, [start]).ravel() * self.cell_m


def free_slots(
    wanted_xy_m: np.ndarray,
    goal_xy_m: np.ndarray,
    grid: SlotGrid,
    clearances: Clearances | None = None,
) -> np.ndarray:
    """(F, 2) slots: the wanted ones where they are free, the others moved to the nearest free grid point.

    A point is free when it is ``clearances.slot_m`` from obstacles, ``clearances.wall_m`` from walls,
    ``clearances.lane_m`` from the walkers' lanes, :data:`LEADER_CLEARANCE_M` from the goal, :data:`SPACING_M` from
    every slot placed before it and reachable on the grid from the goal. The free wanted slots are placed
    first (in follower order), then the others, each at the free point nearest to where it was wanted; a slot
    with no free point left stays where it was wanted.
    """
    clear = clearances or Clearances()
    wanted = np.asarray(wanted_xy_m, float).reshape(-1, 2)
    goal = np.asarray(goal_xy_m, float).reshape(2)
    reach = np.isfinite(grid.path_lengths_m(goal, _passable(grid, goal[None, :])))
    static_ok = (
        (grid.obstacle_m >= clear.slot_m)
        & (grid.wall_m >= clear.wall_m)
        & (grid.lane_m >= clear.lane_m)
        & (np.hypot(*(grid.xy - goal).T) >= LEADER_CLEARANCE_M)
        & reach
    )
    spot_ok = static_ok[grid.index(wanted)] & (np.hypot(*(wanted - goal).T) >= LEADER_CLEARANCE_M)
    out = wanted.copy()
    placed: list[np.ndarray] = []
    order = [j for j in range(len(wanted)) if spot_ok[j]] + [j for j in range(len(wanted)) if not spot_ok[j]]
    for j in order:
        far = all(np.hypot(*(wanted[j] - p)) >= SPACING_M for p in placed)
        if not (spot_ok[j] and far):
            ok = static_ok.copy()
            for p in placed:
                ok &= np.hypot(*(grid.xy - p).T) >= SPACING_M
            candidates = np.flatnonzero(ok)
            if candidates.size:
                out[j] = grid.xy[candidates[int(np.argmin(np.hypot(*(grid.xy[candidates] - wanted[j]).T)))]]
        placed.append(out[j])
    return out


def _passable(grid: SlotGrid, points_xy_m: np.ndarray) -> np.ndarray:
    """(H*W,) cells a path may cross: ``path_margin_m`` clear, or ``exit_margin_m`` within ``exit_radius_m`` of
    one of the (K, 2) points (where a drone stands now)."""
    passable = grid.obstacle_m >= PATH_MARGIN_M
    for p in np.asarray(points_xy_m, float).reshape(-1, 2):
        near = np.hypot(*(grid.xy - p).T) < EXIT_RADIUS_M
        passable |= near & (grid.obstacle_m >= EXIT_MARGIN_M)
    return passable


def assignment_costs_m2(
    followers_xy_m: np.ndarray, slots_xy_m: np.ndarray, grid: SlotGrid
) -> np.ndarray:
    """(F, K) squared grid path length from each follower to each slot (at least the straight distance)."""
    x = np.asarray(followers_xy_m, float).reshape(-1, 2)
    slots = np.asarray(slots_xy_m, float).reshape(-1, 2)
    cells = grid.index(x)
    passable = _passable(grid, x)
    passable[cells] = True  # a follower stands where it is
    cost = np.empty((x.shape[0], slots.shape[0]))
    for k, slot in enumerate(slots):
        length = grid.path_lengths_m(slot, passable)[cells]
        straight = np.hypot(*(x - slot).T)
        cost[:, k] = np.where(np.isfinite(length), np.maximum(length, straight) ** 2, UNREACHABLE_COST_M2)
    return cost


def assign_slots(
    followers_xy_m: np.ndarray, slots_xy_m: np.ndarray, grid: SlotGrid
) -> np.ndarray:
    """(F,) slot index of each follower: Hungarian method on squared grid path lengths (module docstring)."""
    return _hungarian(assignment_costs_m2(followers_xy_m, slots_xy_m, grid))


def _hungarian(cost: np.ndarray) -> np.ndarray:
    rows, cols = linear_sum_assignment(cost)
    out = np.empty(cost.shape[0], int)
    out[rows] = cols
    return out


class SlotAssignment:
    """The goal layout and its assignment, fixed when the leader first reaches the goal (module docstring).

    Args:
        field_: obstacle geometry.
        arena: the floor.
        config: settings.
        clearances: the slots' clearances (defaults: ``Clearances()``).
        dt_s: control period.
        extra_margin_m: (O,) optional distance by which each obstacle standing still counts as larger, m (see
            :class:`SlotGrid`).
    """

    def __init__(
        self,
        field_: ObstacleField,
        arena: Arena,
        config: SlotAssignmentConfig,
        dt_s: float = 1.0 / 24.0,
        clearances: Clearances | None = None,
        extra_margin_m: np.ndarray | None = None,
    ) -> None:
        self.field = field_
        self.extra_margin_m = extra_margin_m
        self.arena = arena
        self.config = config
        self.clearances = clearances or Clearances()
        self.active = config.enabled
        self.reassign_steps = max(1, round(config.reassign_s / dt_s)) if config.reassign_s > 0 else 0
        self.layout_xy_m: np.ndarray | None = None  # (F, 2) the free slots at the goal, in layout order
        self.assignment: np.ndarray | None = None  # (F,) layout index of each follower's slot
        self.reassignments = 0
        self._grid: SlotGrid | None = None
        self._steps = 0

    @property
    def latched(self) -> bool:
        """The layout is fixed."""
        return self.layout_xy_m is not None

    @property
    def slots_xy_m(self) -> np.ndarray | None:
        """(F, 2) each follower's assigned slot (None before the layout is fixed)."""
        return None if self.layout_xy_m is None else self.layout_xy_m[self.assignment]

    def reset(self) -> None:
        self.layout_xy_m, self.assignment, self._grid = None, None, None
        self._steps, self.reassignments = 0, 0

    def update(self, followers_xy_m: np.ndarray) -> np.ndarray:
        """Count one step after the latch; every ``reassign_s`` while a follower is away from its slot,
        take a cheaper assignment from the (F, 2) positions now. Returns each follower's (F, 2) slot."""
        if self.layout_xy_m is None or self._grid is None:
            raise RuntimeError("SlotAssignment.update before latch")
        self._steps += 1
        x = np.asarray(followers_xy_m, float)[:, :2]
        if self.reassign_steps and self._steps % self.reassign_steps == 0:
            away = np.hypot(*(x - self.slots_xy_m).T) > SETTLED_M
            if away.any():
                cost = assignment_costs_m2(x, self.layout_xy_m, self._grid)
                new = _hungarian(cost)
                rows = np.arange(x.shape[0])
                if cost[rows, new].sum() < SWITCH_GAIN * cost[rows, self.assignment].sum():
                    self.assignment = new
                    self.reassignments += 1
        return self.slots_xy_m.copy()

    def latch(
        self,
        goal_xy_m: np.ndarray,
        wanted_xy_m: np.ndarray,
        followers_xy_m: np.ndarray,
        centres: np.ndarray,
        lane_distance_m: Callable[[np.ndarray], np.ndarray] | None = None,
        walking: np.ndarray | None = None,
    ) -> np.ndarray:
        """Fix the layout from the (F, 2) wanted slots at the goal; return each follower's (F, 2) slot.

        ``lane_distance_m`` maps (S, 2) points to their (S,) distance from the nearest known walker's lane;
        ``walking`` (O,) marks the obstacles walking now (not counted larger by ``extra_margin_m``: their lanes
        are kept by ``Clearances.lane_m``).
        """
        extra = self.extra_margin_m
        if extra is not None and walking is not None:
            extra = np.where(walking, 0.0, extra)
        grid = SlotGrid(self.field, centres, self.arena, CELL_M, lane_distance_m, extra)
        self.layout_xy_m = free_slots(wanted_xy_m, goal_xy_m, grid, self.clearances)
        self.assignment = assign_slots(followers_xy_m, self.layout_xy_m, grid)
        self._grid, self._steps = grid, 0
        return self.slots_xy_m.copy()
