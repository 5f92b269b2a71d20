"""Space-time planning among people: where the leader should be at every moment of the next seconds.

The yield check and gap acceptance look a fraction of a second ahead at one drone. A drone that yields along a
walker's lane ahead of them is herded to the lane's end and the wall; one that crosses the first of two close
lanes is caught in the strip between them. A plan over space *and time* sees both: it waits where nobody comes,
and crosses when the walkers are elsewhere.

* **the grid** (:class:`PlanGrid`): the arena in square cells of ``cell_m``; a cell the leader may not enter
  (inside the arena's walls or within ``obstacle_clearance_m`` of an obstacle that is not a person) is blocked;
* **the gaps** (``(N + 1, X, Y)``): at each of the next N steps of ``reach_cells * cell_m / speed_m_s``
  seconds, the smallest body gap a cell's formation would have to a person: the leader in the cell and each
  follower on its slot, every person where the people model predicts them (constant velocity, reflected at
  the remembered ends of their walk and at the arena's walls; a person standing still stays where they are);
* **the widest paths** (:func:`widest_paths`): ``B[n, c]``, the largest smallest gap of any trip from the
  leader's cell now to cell ``c`` at step ``n``, moving at most ``reach_cells`` cells a step (waiting
  included), capped at :data:`REQUIRED_GAP_M` so that every trip keeping that gap counts the same;
* **the choice**: the earliest step at which a trip keeping the required gap reaches the goal and may stay there
  :data:`HOLD_S`; without one, the cell at the horizon with the best capped gap and then the shortest way to the
  goal (a geodesic distance around the blocked cells); the trip to it is read back step by step
  (:func:`trace_back`);
* **the formation inside the arena** (:func:`cheapest_safe_trip`): of the trips that keep the required gap, the
  cheapest, each step costing one plus what its followers' slots lie beyond the arena's walls
  (:meth:`SpaceTimePlanner.slot_step_cost`), a trip still under way at the horizon its cheapest way on
  (:meth:`SpaceTimePlanner.weighted_steps_to_goal`): a plan along a wall would press its outer followers against
  it and lose the formation. Where no trip keeps the required gap, the plan is the cheapest trip that keeps the
  widest trip's level. Of two steps as cheap, the one nearer the goal: a trip sets off early, not late.

The leader flies the plan's point :data:`LOOK_AHEAD_S` ahead; the plan is made again every :data:`REPLAN_S` from
where the leader's reference is (:class:`~impedance_diffusion.control.people.stages.LeaderSpaceTime`).
Everything but :class:`SpaceTimePlanner` is a pure function of arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import grey_dilation, grey_erosion
from skimage.graph import MCP_Geometric

from impedance_diffusion.validation import check_fields, check_int, check_positive

#: Two gaps closer than this are the same level of a widest path (m).
LEVEL_TOLERANCE_M = 1e-6


#: Body gap to every person the plan asks of the leader and of the followers' slots (m): Table I's 0.30 m person
#: clearance plus what the drones trail their plan by.
REQUIRED_GAP_M = 0.40
#: A plan that reaches the goal must be able to stay there this long (s).
HOLD_S = 1.0
#: A cell the plan passes at a step must keep the gap this much longer: the drone is there later than its plan (s).
TRAIL_S = 0.3
#: Within this of the goal only the leader's own gap counts: the followers fly to their goal slots there (m).
GOAL_SLOT_RADIUS_M = 1.0
#: The plan is made again this often (s).
REPLAN_S = 0.25
#: The leader flies to the plan's point this far ahead (s).
LOOK_AHEAD_S = 0.3
#: What a step of a plan costs per metre its formation's deepest slot lies beyond the arena's walls (closer
#: than ``obstacle_clearance_m`` to them), in steps of time: a slot 0.05 m beyond costs as much as waiting (1/m).
SLOT_BEYOND_WALL_COST_PER_M = 20.0
#: A person seen walking this fast hands the leader back to its TTC repulsion and gap acceptance, which are made
#: for fast walkers (gap acceptance's ``min_walker_speed_m_s``), m/s.
MAX_WALKER_SPEED_M_S = 1.2


@dataclass(frozen=True)
class PlanGrid:
    """The grid a space-time plan sweeps (the controller's defaults; the offline bound of
    :mod:`~impedance_diffusion.evaluation.crossing_bound` uses a finer one).

    Attributes:
        cell_m: grid cell, m.
        reach_cells: cells the plan may move in one step (a disc); a step lasts
            ``reach_cells * cell_m / speed_m_s``.
        speed_m_s: speed the plan assumes, m/s.
        horizon_s: how far ahead the plan looks, s.
        obstacle_clearance_m: the leader's centre keeps this far from an obstacle that is not a person and from
            the arena's walls, m.
    """

    cell_m: float = 0.05
    reach_cells: int = 2
    speed_m_s: float = 0.9
    horizon_s: float = 8.0
    obstacle_clearance_m: float = 0.15

    def __post_init__(self) -> None:
        check_fields(self, check_positive, ("cell_m", "speed_m_s", "horizon_s", "obstacle_clearance_m"))
        check_int(type(self).__name__, "reach_cells", self.reach_cells, 1, 10)

    @property
    def step_s(self) -> float:
        return self.reach_cells * self.cell_m / self.speed_m_s


def reflected_inside(xy_m: np.ndarray, size_m: tuple[float, float], radius_m: np.ndarray) -> np.ndarray:
    """(T, P, 2) predicted centres folded back into the arena: a person walks back from a wall (their footprint
    of (P,) radii inside it), never through it."""
    out = np.asarray(xy_m, float).copy()
    r = np.asarray(radius_m, float)[None, :]
    for axis in (0, 1):
        lo, hi = r, np.maximum(size_m[axis] - r, r + 1e-6)
        span = hi - lo
        u = np.mod(out[..., axis] - lo, 2.0 * span)
        out[..., axis] = lo + np.where(u > span, 2.0 * span - u, u)
    return out


def reach_kernel(reach_cells: int) -> np.ndarray:
    """(2R + 1, 2R + 1) bool disc of the cells one step reaches (its centre: waiting)."""
    k = np.arange(-reach_cells, reach_cells + 1)
    return np.hypot(*np.meshgrid(k, k, indexing="ij")) <= reach_cells + 1e-9


def widest_paths(
    gaps_m: np.ndarray, start: tuple[int, int], reach: np.ndarray, cap_m: float = np.inf
) -> np.ndarray:
    """(N + 1, X, Y) the largest smallest gap of any trip from ``start`` at step 0 to each cell at each step.

    Args:
        gaps_m: (N + 1, X, Y) the gap of every cell at every step (-inf: blocked).
        start: the cell at step 0 (its gap counts as ``cap_m``: where the drone is now is no choice of the
            plan's, and a blocked start must not keep it there).
        reach: the cells one step reaches (:func:`reach_kernel`).
        cap_m: gaps above this count as this (every trip that keeps it is as good).
    """
    out = np.full(gaps_m.shape, -np.inf)
    out[0][start] = cap_m
    for n in range(1, gaps_m.shape[0]):
        out[n] = widest_step(out[n - 1], np.minimum(gaps_m[n], cap_m), reach)
    return out


def widest_step(best_m: np.ndarray, gaps_m: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """(X, Y) one step of the widest paths: each cell's own (X, Y) gap now or the best gap ``best_m`` of a cell
    within ``reach`` a step before, whichever is smaller."""
    return np.minimum(gaps_m, grey_dilation(best_m, footprint=reach, mode="constant", cval=-np.inf))


def ahead_min(values: np.ndarray, steps: int) -> np.ndarray:
    """(N, ...) each step's smallest value over itself and the next ``steps`` steps (fewer at the end)."""
    out = np.array(values, copy=True)
    for k in range(1, steps + 1):
        np.minimum(out[:-k], values[k:], out=out[:-k])
    return out


def reach_offsets(reach: np.ndarray) -> np.ndarray:
    """(K, 2) the cell offsets one step reaches (:func:`reach_kernel`), the nearest first (waiting first)."""
    offsets = np.argwhere(reach) - (reach.shape[0] - 1) // 2
    return offsets[np.argsort(np.hypot(offsets[:, 0], offsets[:, 1]), kind="stable")]


def neighbours(cell: np.ndarray, offsets: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(K', 2) the cells ``offsets`` from ``cell`` that lie inside a grid of ``shape``, in the offsets' order."""
    cand = np.asarray(cell)[None] + offsets
    return cand[(cand[:, 0] >= 0) & (cand[:, 0] < shape[0]) & (cand[:, 1] >= 0) & (cand[:, 1] < shape[1])]


def trace_back(best: np.ndarray, step: int, cell: tuple[int, int], reach: np.ndarray) -> np.ndarray:
    """(step + 1, 2) the cells of a trip that reaches ``cell`` at ``step`` with its widest gap ``best[step,
    cell]``, from step 0 (waiting where it may, else the nearest cell that keeps the level)."""
    offsets = reach_offsets(reach)
    cells = [np.array(cell)]
    level = best[step][cell]
    for n in range(step, 0, -1):
        cand = neighbours(cells[-1], offsets, best.shape[1:])
        values = best[n - 1][cand[:, 0], cand[:, 1]]
        good = np.flatnonzero(values >= level - LEVEL_TOLERANCE_M)
        k = int(good[0]) if good.size else int(np.argmax(values))
        cells.append(cand[k])
    return np.array(cells[::-1])


def cheapest_safe_trip(
    safe: np.ndarray,
    arrived: np.ndarray,
    step_cost: np.ndarray,
    terminal_cost: np.ndarray,
    start: tuple[int, int],
    reach: np.ndarray,
) -> tuple[np.ndarray, bool] | None:
    """The cheapest trip from ``start`` at step 0 that is in a ``safe`` cell at every later step.

    Args:
        safe: (N + 1, X, Y) bool, the cells a trip may be in at each step (the start needs not be).
        arrived: (N + 1, X, Y) bool, the cells where the trip ends at each step (the goal, stayed in).
        step_cost: (X, Y) what a step in each cell costs (> 0).
        terminal_cost: (X, Y) what a trip still under way at step N pays for where it is.
        start: the cell at step 0.
        reach: the cells one step reaches (:func:`reach_kernel`).

    Returns:
        ``(cells, arrived)``: (n + 1, 2) the trip's cells from step 0, and whether it ends in ``arrived`` at step
        n (else n = N); None when no trip stays safe. Of two steps as cheap, the one with the smaller
        ``terminal_cost`` is taken: a trip goes on early rather than late, which leaves the predictions less
        time to be wrong.
    """
    last = safe.shape[0] - 1
    cost = np.full(safe.shape, np.inf)
    cost[last] = np.where(safe[last], terminal_cost, np.inf)
    cost[last][arrived[last] & safe[last]] = 0.0
    for n in range(last - 1, -1, -1):
        ahead = grey_erosion(cost[n + 1], footprint=reach, mode="constant", cval=np.inf)
        cost[n] = np.where(safe[n], step_cost + ahead, np.inf)
        if n == 0:
            cost[0][start] = step_cost[start] + ahead[start]
        cost[n][arrived[n] & safe[n]] = 0.0
    if not np.isfinite(cost[0][start]):
        return None
    offsets = reach_offsets(reach)
    cells = [np.array(start)]
    if cost[0][start] == 0.0:
        return np.array(cells), True
    for n in range(1, last + 1):
        cand = neighbours(cells[-1], offsets, safe.shape[1:])
        values = cost[n][cand[:, 0], cand[:, 1]]
        ties = np.flatnonzero(values <= values.min() + LEVEL_TOLERANCE_M)
        k = int(ties[np.argmin(terminal_cost[cand[ties, 0], cand[ties, 1]])])  # as cheap: on towards the goal
        cells.append(cand[k])
        if values[k] == 0.0 and arrived[n][tuple(cand[k])]:
            return np.array(cells), True
    return np.array(cells), False


def geodesic_steps(blocked: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """(X, Y) cells' distance (in cells, 8-connected) to the nearest ``goal`` cell around the ``blocked`` ones
    (inf where none reaches)."""
    dist = np.full(blocked.shape, np.inf)
    frontier = goal & ~blocked
    dist[frontier] = 0.0
    seen = frontier.copy()
    k = np.ones((3, 3), bool)
    n = 0
    while frontier.any():
        n += 1
        grown = grey_dilation(frontier.astype(np.uint8), footprint=k).astype(bool) & ~seen & ~blocked
        dist[grown] = n
        seen |= grown
        frontier = grown
    return dist


@dataclass(frozen=True)
class SpaceTimePlan:
    """A plan made at ``t0_s``: ``xy_m`` (S + 1, 2) where the leader should be at ``t0_s + k * step_s``;
    ``gap_m``: the smallest gap it keeps (capped at the required one); ``reaches_goal``: it ends at the goal."""

    t0_s: float
    step_s: float
    xy_m: np.ndarray
    gap_m: float
    reaches_goal: bool

    def at(self, t_s: float) -> np.ndarray:
        """(2,) the plan's point at ``t_s`` (linear between steps, its last point after its end)."""
        u = max(0.0, (t_s - self.t0_s) / self.step_s)
        k = int(np.clip(np.floor(u), 0, len(self.xy_m) - 1))
        if k >= len(self.xy_m) - 1:
            return self.xy_m[-1].copy()
        f = u - k
        return (1.0 - f) * self.xy_m[k] + f * self.xy_m[k + 1]


class SpaceTimePlanner:
    """The grid of an arena and its blocked cells; :meth:`plan` makes a :class:`SpaceTimePlan`.

    Args:
        size_m: (width, height) of the arena.
        static_gap_m: maps (N, 2) points to their (N,) surface distance from the obstacles that are not people
            (None: none).
        goal_m: (2,) the goal.
        goal_tolerance_m: cells within this of the goal are the goal.
        grid: the grid's cell, reach, speed, horizon and clearance.
    """

    def __init__(
        self,
        size_m: tuple[float, float],
        static_gap_m,
        goal_m: np.ndarray,
        goal_tolerance_m: float,
        grid: PlanGrid | None = None,
    ) -> None:
        self.grid = cfg = grid or PlanGrid()
        self.size_m = (float(size_m[0]), float(size_m[1]))
        xs = np.arange(cfg.cell_m / 2, size_m[0], cfg.cell_m)
        ys = np.arange(cfg.cell_m / 2, size_m[1], cfg.cell_m)
        self.grid_m = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1)  # (X, Y, 2)
        flat = self.grid_m.reshape(-1, 2)
        c = cfg.obstacle_clearance_m
        inside = (
            (flat[:, 0] >= c)
            & (flat[:, 0] <= size_m[0] - c)
            & (flat[:, 1] >= c)
            & (flat[:, 1] <= size_m[1] - c)
        )
        if static_gap_m is not None:
            inside &= np.asarray(static_gap_m(flat), float) >= c
        self.blocked = ~inside.reshape(self.grid_m.shape[:2])
        self.reach = reach_kernel(cfg.reach_cells)
        self.steps = max(1, int(round(cfg.horizon_s / cfg.step_s)))
        self.goal_m = np.asarray(goal_m, float)[:2].copy()
        d_goal = np.hypot(self.grid_m[..., 0] - self.goal_m[0], self.grid_m[..., 1] - self.goal_m[1])
        self.goal = d_goal <= max(goal_tolerance_m, cfg.cell_m * 0.75)
        if not (self.goal & ~self.blocked).any():  # a goal in a blocked cell: its nearest cell is the goal
            self.goal = d_goal <= d_goal.min() + 1e-9
        self.to_goal = geodesic_steps(self.blocked & ~self.goal, self.goal)
        self.near_goal = d_goal <= GOAL_SLOT_RADIUS_M

    def cell_of(self, xy_m: np.ndarray) -> tuple[int, int]:
        shape = self.grid_m.shape[:2]
        i = int(np.clip(np.floor(xy_m[0] / self.grid.cell_m), 0, shape[0] - 1))
        j = int(np.clip(np.floor(xy_m[1] / self.grid.cell_m), 0, shape[1] - 1))
        return i, j

    def gaps_m(
        self,
        centres_m: np.ndarray,
        radius_m: np.ndarray,
        drone_radius_m: float,
        from_slot: np.ndarray | None = None,
    ) -> np.ndarray:
        """(N + 1, X, Y) body gaps from (N + 1, Q, 2) person centres (each seen from one slot) of (Q,) radii,
        each the smallest over the ``TRAIL_S`` after its step; -inf in blocked cells.

        ``from_slot``: (Q,) bool, the centre is a person as a follower's slot sees them; those count only in
        cells farther than :data:`GOAL_SLOT_RADIUS_M` from the goal (near it the followers take their own goal
        slots)."""
        c = np.asarray(centres_m, np.float32)
        steps = c.shape[0]
        out = np.full((steps, *self.grid_m.shape[:2]), np.inf)
        if c.shape[1]:
            xs = self.grid_m[:, 0, 0].astype(np.float32)
            ys = self.grid_m[0, :, 1].astype(np.float32)
            dx2 = (xs[None, None, :] - c[..., 0:1]) ** 2  # (T, Q, X)
            dy2 = (ys[None, None, :] - c[..., 1:2]) ** 2  # (T, Q, Y)
            d = np.sqrt(dx2[..., :, None] + dy2[..., None, :])  # (T, Q, X, Y)
            d -= np.asarray(radius_m, np.float32)[None, :, None, None]
            slot = np.zeros(c.shape[1], bool) if from_slot is None else np.asarray(from_slot, bool)
            if (~slot).any():
                out = d[:, ~slot].min(axis=1).astype(float)
            if slot.any():
                out = np.minimum(out, np.where(self.near_goal, np.inf, d[:, slot].min(axis=1)))
        out -= drone_radius_m
        # clear until the drone is there
        out = ahead_min(out, int(np.ceil(TRAIL_S / self.grid.step_s - 1e-9)))
        out[:, self.blocked] = -np.inf
        return out

    def slot_step_cost(self, offsets_m: np.ndarray) -> np.ndarray:
        """(X, Y) what a step in each cell costs a plan whose followers fly the (F, 2) slot ``offsets_m`` about
        the leader: one, plus :data:`SLOT_BEYOND_WALL_COST_PER_M` per metre the deepest slot lies beyond the
        walls (closer than ``obstacle_clearance_m`` to them); one near the goal, where the followers fly to their
        goal slots."""
        off = np.asarray(offsets_m, float).reshape(-1, 2)
        depth = np.zeros(self.grid_m.shape[:2])
        c = self.grid.obstacle_clearance_m
        for axis in range(2 if off.size else 0):
            at = self.grid_m[..., axis]
            depth = np.maximum(depth, c - (at + off[:, axis].min()))
            depth = np.maximum(depth, at + off[:, axis].max() - (self.size_m[axis] - c))
        return 1.0 + SLOT_BEYOND_WALL_COST_PER_M * np.where(self.near_goal, 0.0, depth)

    def weighted_steps_to_goal(self, step_cost: np.ndarray) -> np.ndarray:
        """(X, Y) each cell's cheapest way to the goal around the blocked cells, in steps each weighed by its
        (X, Y) ``step_cost`` (inf where no way reaches)."""
        costs = np.where(self.blocked & ~self.goal, np.inf, step_cost)
        steps, _ = MCP_Geometric(costs, fully_connected=True).find_costs(starts=np.argwhere(self.goal))
        return np.asarray(steps, float) / self.grid.reach_cells

    def plan(
        self, t_s: float, start_m: np.ndarray, gaps_m: np.ndarray, step_cost: np.ndarray | None = None
    ) -> SpaceTimePlan:
        """The plan from ``start_m`` at ``t_s`` over the (N + 1, X, Y) gaps of the next steps.

        ``step_cost``: (X, Y) what a step in each cell costs (:meth:`slot_step_cost`); given, the plan is the
        cheapest trip that keeps the required gap (:func:`cheapest_safe_trip`; one still under way at the
        horizon pays its :meth:`weighted_steps_to_goal`), where none does the cheapest that keeps the widest
        trip's gap; None: the widest trip."""
        cfg = self.grid
        start = self.cell_of(np.asarray(start_m, float))
        need = REQUIRED_GAP_M - LEVEL_TOLERANCE_M
        hold = max(1, int(np.ceil(HOLD_S / cfg.step_s)))
        # a goal cell may be stayed in from step n when its gap keeps the requirement for the next hold steps
        held_m = ahead_min(gaps_m, hold)
        stay = held_m >= need
        if step_cost is not None:
            to_goal = self.weighted_steps_to_goal(step_cost)
            trip = cheapest_safe_trip(
                gaps_m >= need, stay & self.goal[None], step_cost, to_goal, start, self.reach
            )
            if trip is not None:
                return self._plan_of(t_s, start_m, trip[0], REQUIRED_GAP_M, trip[1])
        best = widest_paths(gaps_m, start, self.reach, REQUIRED_GAP_M)
        level = float(best[-1].max())
        if step_cost is not None and np.isfinite(level):  # no trip keeps the required gap: keep the widest's
            floor = level - LEVEL_TOLERANCE_M
            held = (held_m >= floor) & self.goal[None]
            trip = cheapest_safe_trip(gaps_m >= floor, held, step_cost, to_goal, start, self.reach)
            if trip is not None:
                return self._plan_of(t_s, start_m, trip[0], level, trip[1])
        arrive = (best >= need) & stay & self.goal[None]
        steps = np.flatnonzero(arrive.reshape(arrive.shape[0], -1).any(axis=1))
        if steps.size:
            n = int(steps[0])
            cells = np.argwhere(arrive[n])
            cell = tuple(cells[int(np.argmin(self.to_goal[cells[:, 0], cells[:, 1]]))])
            reaches = True
        else:
            n = best.shape[0] - 1
            last = best[n]
            top = float(last.max())
            level = min(top, REQUIRED_GAP_M)
            ok = last >= level - LEVEL_TOLERANCE_M
            score = np.where(ok, self.to_goal, np.inf)
            if not np.isfinite(score).any():
                score = np.where(ok, 0.0, np.inf)
            cell = np.unravel_index(int(np.argmin(score)), last.shape)
            reaches = False
        cells = trace_back(best, n, cell, self.reach)
        return self._plan_of(t_s, start_m, cells, float(best[n][cell]), reaches)

    def _plan_of(
        self, t_s: float, start_m: np.ndarray, cells: np.ndarray, gap_m: float, reaches: bool
    ) -> SpaceTimePlan:
        """The plan through (S + 1, 2) ``cells`` from ``start_m`` (the goal itself in place of a last goal cell)."""
        xy = self.grid_m[cells[:, 0], cells[:, 1]]
        xy[0] = np.asarray(start_m, float)[:2]
        if reaches:  # the goal cell stands for the goal itself (after the start, which stays)
            xy = np.vstack([xy[: max(len(xy) - 1, 1)], self.goal_m[None]])
        return SpaceTimePlan(t_s, self.grid.step_s, xy, gap_m, reaches)
