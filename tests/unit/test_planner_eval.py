"""The planner evaluator: MovingAI cases (.scen rows, small maps, seeds), per-case rows, trust metrics."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from impedance_diffusion.cli.main import main
from impedance_diffusion.errors import InputError
from impedance_diffusion.evaluation.planner_cases import _grid_case, cases_from_movingai
from impedance_diffusion.evaluation.planner_eval import _score
from impedance_diffusion.planning.base import Plan
from impedance_diffusion.planning.metrics import auroc, through_wall


def _write_map(folder, name, grid: np.ndarray, scen_rows=None):
    rows = ["".join("@" if b else "." for b in row) for row in grid]
    text = f"type octile\nheight {grid.shape[0]}\nwidth {grid.shape[1]}\nmap\n" + "\n".join(rows) + "\n"
    (folder / f"{name}.map").write_text(text)
    if scen_rows is not None:
        lines = ["version 1"] + [
            f"0\t{name}.map\t{grid.shape[1]}\t{grid.shape[0]}\t{sx}\t{sy}\t{gx}\t{gy}\t0.0"
            for sx, sy, gx, gy in scen_rows
        ]
        (folder / f"{name}.map.scen").write_text("\n".join(lines) + "\n")


def _room(size: int) -> np.ndarray:
    grid = np.zeros((size, size), dtype=bool)
    grid[:, size // 2] = True
    grid[size // 2 - 3 : size // 2 + 3, size // 2] = False  # a door in the middle wall
    return grid


def test_scen_rows_are_used_on_a_64x64_map(tmp_path):
    rows = [(3, 5, 60, 50), (10, 40, 55, 8), (30, 2, 33, 61)]
    _write_map(tmp_path, "room64", _room(64), rows)
    cases = cases_from_movingai(tmp_path, pairs_per_map=10)
    assert len(cases) == 3
    by_row = {c.name: c for c in cases}
    for index, (sx, sy, gx, gy) in enumerate(rows):
        case = by_row[f"room64/scen{index}"]
        assert case.start_px == (float(sx), float(sy)) and case.goal_px == (float(gx), float(gy))
        assert case.image.shape == (64, 64, 3)


def test_small_maps_without_scen_and_the_seed_changes_the_pairs(tmp_path):
    _write_map(tmp_path, "room32", _room(32))
    a = cases_from_movingai(tmp_path, pairs_per_map=3, seed=0)
    b = cases_from_movingai(tmp_path, pairs_per_map=3, seed=0)
    c = cases_from_movingai(tmp_path, pairs_per_map=3, seed=1)
    assert len(a) == 3 and a[0].image.shape == (32, 32, 3)
    assert [x.start_px for x in a] == [x.start_px for x in b]
    assert [x.start_px for x in a] != [x.start_px for x in c]
    assert len({x.name for x in a}) == 3


def test_cell_size_sets_the_metres(tmp_path):
    _write_map(tmp_path, "room64", _room(64), [(3, 5, 60, 50)])
    fine = cases_from_movingai(tmp_path, cell_m=0.05)[0]
    coarse = cases_from_movingai(tmp_path, cell_m=0.1)[0]
    np.testing.assert_allclose(fine.reference_path_m * 2.0, coarse.reference_path_m)
    assert fine.spacing_m == pytest.approx(0.005)


def test_wrong_folder_is_one_line(tmp_path, capsys):
    with pytest.raises(InputError, match="no MovingAI .map files"):
        cases_from_movingai(tmp_path)
    code = main(["eval", "planner", "--planner", "astar", "--movingai", str(tmp_path / "nowhere")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "not found" in err[0]


def test_per_case_rows_have_pixels_unique_ids_and_trust_metrics(tmp_path, capsys):
    _write_map(tmp_path, "room64", _room(64), [(3, 5, 60, 50), (10, 40, 55, 8)])
    _write_map(tmp_path, "room32", _room(32))
    out = tmp_path / "result.json"
    code = main(
        ["eval", "planner", "--planner", "astar", "--movingai", str(tmp_path), "--pairs-per-map", "2",
         "--out", str(out), "--images-out", str(tmp_path / "images"), "-q"]
    )  # fmt: skip
    capsys.readouterr()
    assert code == 0
    result = json.loads(out.read_text())
    rows = result["per_sample"]
    assert len(rows) == 4 and len({r["name"] for r in rows}) == 4
    for row in rows:
        assert len(row["start_px"]) == 2 and len(row["goal_px"]) == 2 and row["image_id"]
        assert row["valid"] and row["collision_free"] and not row["through_wall"]
        assert not row["crosses_occupancy"]
    agg = result["aggregate"]
    assert agg["invalid_share"] == 0.0 and agg["through_wall_share_valid"] == 0.0
    assert agg["collision_free_share_valid"] == 1.0
    # one picture per distinct crop; the same crop renders the same image in every case that uses it
    assert len(list((tmp_path / "images").glob("*.png"))) == len({r["image_id"] for r in rows}) == 2


def test_through_wall_and_grazing():
    grid = np.zeros((20, 20), dtype=bool)
    grid[2:18, 10] = True
    assert through_wall(np.array([[5.0, 10.0], [15.0, 10.0]]), grid)  # straight through, way round is long
    assert not through_wall(np.array([[5.0, 19.0], [15.0, 19.0]]), grid)  # below the wall's end
    corner = np.zeros((20, 20), dtype=bool)
    corner[5:15, 5:15] = True
    # clips the block's corner: inside for about one cell, the way round barely longer
    assert not through_wall(np.array([[3.0, 14.6], [6.0, 17.6]]), corner)


def test_auroc():
    assert auroc(np.array([0.9, 0.8, 0.1, 0.2]), np.array([True, True, False, False])) == 1.0
    assert auroc(np.array([0.5, 0.5]), np.array([True, False])) == 0.5
    assert auroc(np.array([0.1, 0.2]), np.array([True, True])) is None


def test_invalid_plans_count_in_the_shares():
    """An invalid plan is counted in invalid_share; a valid one through a wall in through_wall_share_valid."""
    free = np.zeros((16, 16), dtype=bool)
    wall = free.copy()
    wall[:14, 8] = True  # the way round is by the door at rows 14-15
    case = _grid_case(free, (2, 2), (13, 13), "open", "g", "open.map@0,0+16x16", 0.1, 0)
    walled = _grid_case(wall, (2, 2), (13, 13), "walled", "g", "walled.map@0,0+16x16", 0.1, 0)
    straight = Plan(np.array([[2.0, 2.0], [13.0, 13.0]]), None, "x", 0.0, valid=False, failure_reason="gap")
    result = _score("x", [case, walled], [straight, replace(straight, valid=True, failure_reason=None)])
    rows = result["per_sample"]
    assert rows[0]["valid"] is False and rows[0]["failure_reason"] == "gap"
    assert rows[1]["through_wall"] and rows[1]["crosses_occupancy"] and not rows[1]["collision_free"]
    agg = result["aggregate"]
    assert agg["invalid_share"] == 0.5 and agg["through_wall_share_valid"] == 1.0
    assert agg["collision_free_share_valid"] == 0.0
