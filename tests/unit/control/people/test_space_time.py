"""The leader's space-time plan among people: widest paths over time, the trip read back, the choice."""

from __future__ import annotations

import numpy as np
import pytest

from impedance_diffusion.control.people.space_time import (
    REQUIRED_GAP_M,
    SLOT_BEYOND_WALL_COST_PER_M,
    PlanGrid,
    SpaceTimePlan,
    SpaceTimePlanner,
    cheapest_safe_trip,
    geodesic_steps,
    reach_kernel,
    trace_back,
    widest_paths,
)
from impedance_diffusion.errors import ConfigError

CFG = PlanGrid(horizon_s=6.0)
ARENA = (3.0, 2.0)
DRONE_R = 0.05
PERSON_R = 0.25


def _planner(grid: PlanGrid = CFG, static_gap_m=None, goal=(2.7, 1.0)) -> SpaceTimePlanner:
    return SpaceTimePlanner(ARENA, static_gap_m, np.array(goal), 0.10, grid)


def _walker_centres(planner: SpaceTimePlanner, x_m: float, y0_m: float, vy_m_s: float) -> np.ndarray:
    """(N + 1, 1, 2) a person walking along x = ``x_m`` from ``y0_m`` at ``vy_m_s``."""
    t = np.arange(planner.steps + 1) * planner.grid.step_s
    return np.stack([np.full_like(t, x_m), y0_m + vy_m_s * t], axis=1)[:, None, :]


def _gap_along(plan: SpaceTimePlan, centres: np.ndarray) -> float:
    """Smallest body gap of the plan's points to the person at the same steps."""
    n = min(len(plan.xy_m), len(centres))
    d = np.hypot(*(plan.xy_m[:n] - centres[:n, 0]).T) - PERSON_R - DRONE_R
    return float(d.min())


def test_the_widest_path_goes_through_the_gap_in_a_wall_and_keeps_its_level():
    gaps = np.ones((16, 9, 9))
    gaps[:, 4, :] = 0.1  # a wall of small gaps across the grid ...
    gaps[:, 4, 7] = 0.8  # ... with one wide hole
    reach = reach_kernel(1)
    best = widest_paths(gaps, (0, 4), reach)
    assert best[15, 8, 4] == pytest.approx(0.8)  # through the hole, not the wall
    cells = trace_back(best, 15, (8, 4), reach)
    assert tuple(cells[0]) == (0, 4) and tuple(cells[-1]) == (8, 4)
    assert np.abs(np.diff(cells, axis=0)).max() <= 1  # one cell a step at most
    assert min(gaps[n][tuple(c)] for n, c in enumerate(cells)) == pytest.approx(0.8)


def test_the_cap_makes_every_trip_that_keeps_it_equal():
    gaps = np.ones((5, 6, 6))
    gaps[:, 2, :] = 0.5
    best = widest_paths(gaps, (0, 0), reach_kernel(1), cap_m=0.4)
    assert best.max() == pytest.approx(0.4)


def test_a_trip_cannot_outrun_its_reach():
    best = widest_paths(np.ones((3, 10, 10)), (0, 0), reach_kernel(2))
    assert np.isfinite(best[2, 4, 0]) and not np.isfinite(best[2, 5, 0])


def test_the_geodesic_distance_goes_round_a_wall():
    blocked = np.zeros((7, 7), bool)
    blocked[3, :6] = True
    goal = np.zeros((7, 7), bool)
    goal[6, 0] = True
    steps = geodesic_steps(blocked, goal)
    assert steps[6, 0] == 0
    assert steps[0, 0] > 6  # round the wall's open end, not through it
    assert np.isinf(steps[3, 0])


def test_an_empty_arena_plan_goes_straight_to_the_goal():
    planner = _planner()
    none = np.zeros((planner.steps + 1, 0, 2))
    plan = planner.plan(0.0, np.array([0.3, 1.0]), planner.gaps_m(none, np.zeros(0), DRONE_R))
    assert plan.reaches_goal
    assert np.hypot(*(plan.xy_m[-1] - [2.7, 1.0])) <= 0.10
    # as fast as the planned speed allows (within a step)
    assert (len(plan.xy_m) - 1) * plan.step_s == pytest.approx(2.4 / CFG.speed_m_s, abs=2 * plan.step_s)


def test_the_plan_keeps_the_required_gap_from_a_walker_crossing_the_way():
    planner = _planner()
    walker = _walker_centres(planner, 1.5, 0.0, 0.5)  # walks up across y = 1.0 at 0.5 m/s
    plan = planner.plan(0.0, np.array([0.3, 1.0]), planner.gaps_m(walker, np.array([PERSON_R]), DRONE_R))
    assert plan.reaches_goal
    assert plan.gap_m == pytest.approx(REQUIRED_GAP_M)
    assert _gap_along(plan, walker) >= REQUIRED_GAP_M - CFG.cell_m  # within a cell of the grid
    # a straight flight at the same speed would have met the walker
    straight = np.stack([0.3 + CFG.speed_m_s * np.arange(len(walker)) * CFG.step_s, np.ones(len(walker))], 1)
    straight = np.minimum(straight, [[2.7, 1.0]])
    assert (np.hypot(*(straight - walker[:, 0]).T) - PERSON_R - DRONE_R).min() < 0.2


def test_a_step_that_puts_a_slot_beyond_a_wall_costs_more_away_from_the_goal():
    planner = _planner()  # arena 3 x 2 m, goal (2.7, 1.0)
    offsets = np.array([[-0.3, 0.45], [-0.3, -0.45]])  # two slots trailing the leader
    cost = planner.slot_step_cost(offsets)
    assert cost[planner.cell_of(np.array([1.0, 1.0]))] == 1.0  # every slot inside
    low = cost[planner.cell_of(np.array([1.0, 0.55]))]  # cell centre y = 0.575: the lower slot at 0.125
    assert low == pytest.approx(1.0 + SLOT_BEYOND_WALL_COST_PER_M * 0.025)  # 0.025 m into the walls' margin
    assert cost[planner.cell_of(np.array([2.5, 0.3]))] == 1.0  # near the goal the slots are the goal's


def test_the_cheapest_safe_trip_goes_round_what_is_unsafe_and_says_when_none_is_safe():
    safe = np.ones((30, 5, 9), bool)
    safe[:, 2, :8] = False  # a wall with a hole at y = 8
    arrived = np.zeros_like(safe)
    arrived[:, 4, 0] = True
    cost = np.ones((5, 9))
    trip = cheapest_safe_trip(safe, arrived, cost, np.zeros((5, 9)), (0, 0), reach_kernel(1))
    assert trip is not None
    cells, reached = trip
    assert reached and tuple(cells[-1]) == (4, 0)
    assert all(safe[n][tuple(c)] for n, c in enumerate(cells) if n > 0)
    assert any(c[1] == 8 for c in cells)  # through the hole
    safe[:, 2, 8] = False  # no way to the goal: the trip waits where it is safe
    cells, reached = cheapest_safe_trip(safe, arrived, cost, np.zeros((5, 9)), (0, 0), reach_kernel(1))
    assert not reached and (cells[:, 0] < 2).all()
    safe[10:, :2] = False  # and from step 10 nowhere on this side is safe
    assert cheapest_safe_trip(safe, arrived, cost, np.zeros((5, 9)), (0, 0), reach_kernel(1)) is None


def test_the_weighted_way_to_the_goal_goes_round_costly_cells():
    planner = _planner()
    cost = np.ones(planner.grid_m.shape[:2])
    plain = planner.weighted_steps_to_goal(cost)
    start = planner.cell_of(np.array([0.3, 1.0]))
    assert plain[start] == pytest.approx(planner.to_goal[start] / CFG.reach_cells, rel=0.1)
    cost[:, 15:25] = 50.0  # a costly band across the straight way (y 0.75-1.25) ...
    cost[:, 35:] = 1.0
    dear = planner.weighted_steps_to_goal(cost)
    assert (
        plain[start] < dear[start] < 50.0 * plain[start] / 4
    )  # ... a way round it is far cheaper than across


def test_the_plan_keeps_its_slots_inside_the_arena_when_it_can():
    def bar_with_two_holes(points_m: np.ndarray) -> np.ndarray:
        """A wall across x = 1.5 with a hole by the lower wall (y 0.15-0.45) and one in the middle (1.2-1.6)."""
        x, y = points_m[:, 0], points_m[:, 1]
        hole = ((y > 0.15) & (y < 0.45)) | ((y > 1.2) & (y < 1.6))
        return np.where((np.abs(x - 1.5) < 0.3) & ~hole, 0.0, 1.0)

    planner = _planner(static_gap_m=bar_with_two_holes, goal=(2.7, 0.7))
    offsets = np.array([[-0.3, -0.45]])  # a slot below the leader
    none = np.zeros((planner.steps + 1, 0, 2))
    gaps = planner.gaps_m(none, np.zeros(0), DRONE_R)

    def lowest_slot_at_the_wall(plan: SpaceTimePlan) -> float:
        at = np.abs(plan.xy_m[:, 0] - 1.5) < 0.3
        return float((plan.xy_m[at, 1] - 0.45).min())

    straight = planner.plan(0.0, np.array([0.6, 0.7]), gaps)
    assert straight.reaches_goal and lowest_slot_at_the_wall(straight) < 0.0  # the near hole: slot beyond
    plan = planner.plan(0.0, np.array([0.6, 0.7]), gaps, planner.slot_step_cost(offsets))
    assert plan.reaches_goal and plan.gap_m == pytest.approx(REQUIRED_GAP_M)
    assert lowest_slot_at_the_wall(plan) >= CFG.obstacle_clearance_m  # the middle hole: the slot inside


def test_a_goal_a_standing_person_crowds_is_not_reached_but_approached():
    planner = _planner()
    person = np.broadcast_to(np.array([[[2.7, 1.45]]]), (planner.steps + 1, 1, 2))  # 0.15 m from the goal
    plan = planner.plan(0.0, np.array([0.3, 1.0]), planner.gaps_m(person, np.array([PERSON_R]), DRONE_R))
    assert not plan.reaches_goal
    assert _gap_along(plan, person) >= REQUIRED_GAP_M - CFG.cell_m
    assert np.hypot(*(plan.xy_m[-1] - [2.7, 1.0])) < 0.5  # as near the goal as the gap allows


def test_the_leader_keeps_out_of_blocked_cells():
    def pole_gap(points_m):
        return np.hypot(points_m[:, 0] - 1.5, points_m[:, 1] - 1.0) - 0.3

    planner = _planner(static_gap_m=pole_gap)
    none = np.zeros((planner.steps + 1, 0, 2))
    plan = planner.plan(0.0, np.array([0.3, 1.0]), planner.gaps_m(none, np.zeros(0), DRONE_R))
    assert plan.reaches_goal
    assert pole_gap(plan.xy_m[1:]).min() >= CFG.obstacle_clearance_m - 1e-9


def test_a_plan_is_read_between_its_steps_and_held_at_its_end():
    plan = SpaceTimePlan(1.0, 0.5, np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), 0.4, True)
    np.testing.assert_allclose(plan.at(1.25), [0.5, 0.0])
    np.testing.assert_allclose(plan.at(1.75), [1.0, 0.5])
    np.testing.assert_allclose(plan.at(9.0), [1.0, 1.0])
    np.testing.assert_allclose(plan.at(0.0), [0.0, 0.0])


def test_a_bad_grid_names_its_field():
    with pytest.raises(ConfigError, match="cell_m"):
        PlanGrid(cell_m=0.0)
    with pytest.raises(ConfigError, match="reach_cells"):
        PlanGrid(reach_cells=0)


def test_a_plan_from_a_goal_cell_still_ends_on_the_goal_itself():
    planner = _planner()
    none = np.zeros((planner.steps + 1, 0, 2))
    start = np.array(
        [2.6001, 1.0499]
    )  # in a goal cell (its centre is within the tolerance), 0.11 m from the goal
    plan = planner.plan(0.0, start, planner.gaps_m(none, np.zeros(0), DRONE_R))
    assert plan.reaches_goal
    np.testing.assert_allclose(plan.xy_m[-1], [2.7, 1.0])


def test_a_predicted_person_walks_back_from_a_wall_never_through_it():
    from impedance_diffusion.control.people.space_time import reflected_inside

    xy = np.array([[[1.0, 0.1]], [[1.0, -0.5]], [[3.6, 3.0]]])  # (T, 1, 2), past the walls of a 3.5 m arena
    np.testing.assert_allclose(
        reflected_inside(xy, (3.5, 3.5), np.array([0.25]))[:, 0], [[1.0, 0.4], [1.0, 1.0], [2.9, 3.0]]
    )
    inside = np.array([[[1.0, 1.0]]])
    np.testing.assert_allclose(reflected_inside(inside, (3.5, 3.5), np.array([0.25])), inside)
