"""A* on hand-made and random grids, Dijkstra cost-to-go, and the AStarPlanner plan wrapper."""

from __future__ import annotations

import math

import numpy as np
import pytest

from impedance_diffusion.errors import ConfigError, InputError
from impedance_diffusion.planning.astar import (
    SQRT2,
    AStarPlanner,
    astar_grid,
    cells_rc_to_px,
    cost_to_go_grid,
    octile_distance,
    px_to_cell_rc,
)
from impedance_diffusion.planning.base import Planner


def grid(rows: list[str]) -> np.ndarray:
    """'#' = blocked, '.' = free."""
    return np.array([[ch == "#" for ch in r] for r in rows], dtype=bool)


def check_path_valid(occ: np.ndarray, cells: np.ndarray, corner_cutting: bool = False) -> float:
    """Assert every step is a legal move on free cells; return the summed step cost."""
    assert not occ[cells[:, 0], cells[:, 1]].any()
    cost = 0.0
    for (r0, c0), (r1, c1) in zip(cells[:-1], cells[1:], strict=True):
        dr, dc = int(r1 - r0), int(c1 - c0)
        assert max(abs(dr), abs(dc)) == 1
        if dr and dc:
            if not corner_cutting:
                assert not occ[r0 + dr, c0] and not occ[r0, c0 + dc]
            cost += SQRT2
        else:
            cost += 1.0
    return cost


def test_straight_line_on_empty_grid():
    occ = np.zeros((5, 7), dtype=bool)
    path = astar_grid(occ, (2, 0), (2, 6))
    assert path is not None
    assert path.cost == 6.0
    np.testing.assert_array_equal(path.cells_rc, [[2, c] for c in range(7)])
    assert path.cells_rc.dtype == np.int64


def test_diagonal_and_octile_costs_on_empty_grid():
    occ = np.zeros((8, 8), dtype=bool)
    assert astar_grid(occ, (0, 0), (4, 4)).cost == pytest.approx(4 * SQRT2, abs=1e-12)
    p = astar_grid(occ, (0, 0), (2, 5))
    assert p.cost == pytest.approx(3 + 2 * SQRT2, abs=1e-12)
    assert p.num_cells == 6  # 5 moves
    assert octile_distance((0, 0), (2, 5)) == pytest.approx(3 + 2 * SQRT2, abs=1e-12)


def test_no_corner_cutting_past_one_blocked_cell():
    occ = grid([".#", ".."])
    p = astar_grid(occ, (0, 0), (1, 1))
    assert p.cost == 2.0
    np.testing.assert_array_equal(p.cells_rc, [[0, 0], [1, 0], [1, 1]])
    assert astar_grid(occ, (0, 0), (1, 1), corner_cutting=True).cost == pytest.approx(SQRT2)


def test_diagonal_gap_between_two_blocks_is_closed():
    occ = grid([".#", "#."])
    assert astar_grid(occ, (0, 0), (1, 1)) is None
    cut = astar_grid(occ, (0, 0), (1, 1), corner_cutting=True)
    assert cut is not None and cut.num_cells == 2


def test_unreachable_goal_behind_wall_returns_none():
    occ = grid(["..#..", "..#..", "..#.."])
    assert astar_grid(occ, (0, 0), (2, 4)) is None


def test_detour_around_wall_is_optimal():
    occ = grid([".....", ".###.", "....."])
    p = astar_grid(occ, (1, 0), (1, 4))
    # Both diagonals past the wall's ends would cut a corner: up 1, right 4, down 1.
    assert p.cost == 6.0
    assert check_path_valid(occ, p.cells_rc) == pytest.approx(p.cost)


def test_start_equals_goal():
    p = astar_grid(np.zeros((3, 3), dtype=bool), (1, 1), (1, 1))
    assert p.cost == 0.0
    np.testing.assert_array_equal(p.cells_rc, [[1, 1]])


@pytest.mark.parametrize(
    ("start", "goal", "fragment"),
    [
        ((5, 0), (0, 0), "(5, 0)"),
        ((0, -1), (0, 0), "(0, -1)"),
        ((0, 0), (0, 9), "(0, 9)"),
        ((0, 1), (0, 0), "blocked"),
        ((0, 0), (0, 1), "blocked"),
        ((0.0, 1), (0, 0), "integers"),
        ((0,), (0, 0), "pair"),
    ],
)
def test_bad_start_or_goal_raises_input_error_naming_value(start, goal, fragment):
    occ = grid([".#.", "...", "..."])
    with pytest.raises(InputError, match=fragment.replace("(", r"\(").replace(")", r"\)")):
        astar_grid(occ, start, goal)


def test_bad_grids_raise_input_error():
    with pytest.raises(InputError, match="shape"):
        astar_grid(np.zeros(5, dtype=bool), (0, 0), (0, 1))
    with pytest.raises(InputError, match="dtype"):
        astar_grid(np.zeros((3, 3), dtype=float), (0, 0), (0, 1))
    # Integer grids are accepted (non-zero = blocked).
    assert astar_grid(np.array([[0, 1], [0, 0]], dtype=np.uint8), (0, 0), (1, 1)).cost == 2.0


def test_matches_dijkstra_on_random_grids():
    rng = np.random.default_rng(1234)
    checked = 0
    for _ in range(12):
        occ = rng.random((24, 31)) < 0.3
        free = np.argwhere(~occ)
        s, g = free[rng.choice(len(free), size=2, replace=False)]
        ctg = cost_to_go_grid(occ, tuple(g))
        # Admissible heuristic: octile never exceeds the true cost-to-go.
        rr, cc = np.nonzero(np.isfinite(ctg))
        octile = (
            np.abs(rr - g[0])
            + np.abs(cc - g[1])
            + (SQRT2 - 2) * np.minimum(np.abs(rr - g[0]), np.abs(cc - g[1]))
        )
        assert (octile <= ctg[rr, cc] + 1e-9).all()
        path = astar_grid(occ, tuple(s), tuple(g))
        if math.isinf(ctg[tuple(s)]):
            assert path is None
            continue
        checked += 1
        assert path.cost == pytest.approx(ctg[tuple(s)], abs=1e-9)
        assert check_path_valid(occ, path.cells_rc) == pytest.approx(path.cost, abs=1e-9)
        np.testing.assert_array_equal(path.cells_rc[0], s)
        np.testing.assert_array_equal(path.cells_rc[-1], g)
    assert checked >= 6


def test_cost_to_go_blocked_and_goal_values():
    occ = grid(["...", ".#.", "..."])
    ctg = cost_to_go_grid(occ, (0, 0))
    assert ctg[0, 0] == 0.0
    assert math.isinf(ctg[1, 1])
    assert ctg[2, 2] == 4.0  # centre blocked: every diagonal past it would cut its corner
    assert cost_to_go_grid(occ, (0, 0), corner_cutting=True)[2, 2] == pytest.approx(2 + SQRT2)
    assert ctg[0, 2] == 2.0


def test_deterministic_and_read_only():
    rng = np.random.default_rng(10)
    occ = rng.random((40, 40)) < 0.25
    occ[0, 0] = occ[39, 39] = False
    a = astar_grid(occ, (0, 0), (39, 39))
    b = astar_grid(occ, (0, 0), (39, 39))
    assert a is not None
    np.testing.assert_array_equal(a.cells_rc, b.cells_rc)
    with pytest.raises(ValueError):
        a.cells_rc[0, 0] = 5


def test_random_64x64_grid_corner_to_corner():
    """The case ``scripts/bench_astar.py`` times; here only the answer is checked."""
    rng = np.random.default_rng(3)
    occ = rng.random((64, 64)) < 0.2
    occ[0, 0] = occ[63, 63] = False
    path = astar_grid(occ, (0, 0), (63, 63))
    assert path is not None
    assert tuple(path.cells_rc[0]) == (0, 0) and tuple(path.cells_rc[-1]) == (63, 63)
    assert not occ[path.cells_rc[:, 0], path.cells_rc[:, 1]].any()
    assert np.abs(np.diff(path.cells_rc, axis=0)).max() == 1  # 8-connected steps


def test_pixel_conversions():
    np.testing.assert_array_equal(cells_rc_to_px(np.array([[2, 5], [0, 1]])), [[5.0, 2.0], [1.0, 0.0]])
    assert px_to_cell_rc((3.4, 7.6)) == (8, 3)
    assert px_to_cell_rc((2.5, 0.49)) == (0, 3)
    with pytest.raises(InputError, match="finite"):
        px_to_cell_rc((math.nan, 1.0))


def test_planner_plan_on_grid():
    occ = grid([".....", ".###.", "....."])
    planner = AStarPlanner()
    plan = planner.plan_on_grid(occ, (0.2, 1.4), (3.6, 0.7), pixels_to_metres=lambda px: px * 0.1 + 1.0)
    np.testing.assert_array_equal(plan.path_px[0], [0.0, 1.0])
    np.testing.assert_array_equal(plan.path_px[-1], [4.0, 1.0])
    assert plan.planner == "astar" and plan.confidence == 1.0
    assert plan.info["cost_px"] == 6.0
    np.testing.assert_allclose(plan.path_m, plan.path_px * 0.1 + 1.0)
    assert plan.inference_ms >= 0.0
    assert AStarPlanner().plan_on_grid(occ, (0, 0), (4, 0)).path_m is None


def test_planner_errors_and_protocol():
    occ = grid([".#.", ".#.", ".#."])
    planner = AStarPlanner()
    assert isinstance(planner, Planner)
    with pytest.raises(InputError, match="blocked"):
        planner.plan_on_grid(occ, (1.2, 0.0), (2.0, 2.0))
    with pytest.raises(InputError, match="no path"):
        planner.plan_on_grid(occ, (0.0, 0.0), (2.0, 2.0))
    with pytest.raises(ConfigError, match="occupancy_fn"):
        planner.plan(np.zeros((3, 3, 3), dtype=np.uint8), (0.0, 0.0), (0.0, 2.0))
    with pytest.raises(ConfigError, match="pixels_to_metres"):
        AStarPlanner(pixels_to_metres=3.0)


def test_planner_plan_with_occupancy_fn():
    image = np.full((4, 6, 3), 255, dtype=np.uint8)
    image[:3, 3] = 0  # a dark wall with a gap in the bottom row
    planner = AStarPlanner(occupancy_fn=lambda img: img[..., 0] < 128, pixels_to_metres=lambda px: px * 2.0)
    plan = planner.plan(image, (0.0, 0.0), (5.0, 0.0))
    # (0,0) -> (3,2): 1 + 2 sqrt2; through the gap (3,3) to (3,4): 2; up to (0,5): 2 + sqrt2.
    assert plan.info["cost_px"] == pytest.approx(5 + 3 * SQRT2)
    assert plan.path_m is not None and plan.path_m.shape == plan.path_px.shape
