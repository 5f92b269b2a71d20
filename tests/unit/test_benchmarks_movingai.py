"""Benchmark readers, and A* against the MovingAI optimal lengths and TransPath cost-to-go maps."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from impedance_diffusion.errors import InputError
from impedance_diffusion.planning.astar import SQRT2, astar_grid, cost_to_go_grid
from impedance_diffusion.planning.benchmarks import (
    GridMap,
    MovingAIScenario,
    list_movingai_pairs,
    read_movingai_map,
    read_movingai_scen,
    read_transpath_xml,
)

from ..conftest import BENCHMARKS_DIR

BENCH = BENCHMARKS_DIR
needs_bench = pytest.mark.skipif(
    BENCH is None,
    reason="benchmark data not found: set IMPDIFF_BENCHMARKS_DIR or place it at <repo>/../shared/benchmarks",
)
PAIRS = list_movingai_pairs(BENCH / "movingai") if BENCH is not None else []
TRANSPATH = sorted((BENCH / "transpath_ood").glob("*.xml")) if BENCH is not None else []


@cache
def _load(pair_index: int) -> tuple[GridMap, tuple[MovingAIScenario, ...]]:
    mp, scen = PAIRS[pair_index]
    return read_movingai_map(mp), read_movingai_scen(scen)


def _sample_rows(rows: tuple[MovingAIScenario, ...], n_buckets: int) -> list[int]:
    """Row indices: the first row of ``n_buckets`` buckets spread evenly from 0 to the largest (included)."""
    buckets = sorted({r.bucket for r in rows})
    picks = sorted({buckets[round(i)] for i in np.linspace(0, len(buckets) - 1, n_buckets)})
    first = {}
    for i, r in enumerate(rows):
        first.setdefault(r.bucket, i)
    return [first[b] for b in picks]


def _check_rows(pair_index: int, n_buckets: int) -> int:
    grid_map, rows = _load(pair_index)
    indices = _sample_rows(rows, n_buckets)
    for i in indices:
        row = rows[i]
        path = astar_grid(grid_map.occupied, row.start_rc, row.goal_rc)
        assert path is not None, f"{grid_map.name} row {i}: no path"
        assert abs(path.cost - row.optimal_length) < 1e-6, (
            f"{grid_map.name} row {i} (bucket {row.bucket}): A* {path.cost!r} vs {row.optimal_length!r}"
        )
        assert tuple(path.cells_rc[0]) == row.start_rc and tuple(path.cells_rc[-1]) == row.goal_rc
        assert not grid_map.occupied[path.cells_rc[:, 0], path.cells_rc[:, 1]].any()
    return len(indices)


@needs_bench
def test_all_five_movingai_maps_found():
    assert [m.name for m, _ in PAIRS] == [
        "arena2.map",
        "maze512-1-0.map",
        "random512-10-0.map",
        "8room_000.map",
        "Berlin_0_512.map",
    ]


@needs_bench
@pytest.mark.parametrize("pair_index", range(5))
def test_movingai_maps_and_scenarios_agree(pair_index):
    grid_map, rows = _load(pair_index)
    assert len(rows) > 100
    assert all(r.map_name == grid_map.name for r in rows)
    assert {(r.map_width, r.map_height) for r in rows} == {(grid_map.width, grid_map.height)}
    starts = np.array([r.start_rc for r in rows])
    goals = np.array([r.goal_rc for r in rows])
    assert not grid_map.occupied[starts[:, 0], starts[:, 1]].any()
    assert not grid_map.occupied[goals[:, 0], goals[:, 1]].any()
    assert 0.0 < grid_map.occupied.mean() < 0.7
    assert not grid_map.occupied.flags.writeable


@needs_bench
def test_arena2_first_row_parsed_exactly():
    grid_map, rows = _load(0)
    assert (grid_map.height, grid_map.width) == (209, 281)
    first = rows[0]
    assert first == MovingAIScenario(0, "arena2.map", 281, 209, (99, 159), (101, 162), 3.82842712)
    assert first.start_rc == (159, 99) and first.goal_rc == (162, 101)


@needs_bench
@pytest.mark.parametrize("pair_index", range(5))
def test_astar_matches_movingai_optimal_lengths(pair_index):
    assert _check_rows(pair_index, n_buckets=8) >= 8


@pytest.mark.slow
@needs_bench
@pytest.mark.parametrize("pair_index", range(5))
def test_astar_matches_movingai_optimal_lengths_large_sample(pair_index):
    assert _check_rows(pair_index, n_buckets=60) >= 60


@needs_bench
def test_transpath_instances_read_and_match_cost_to_go():
    assert len(TRANSPATH) == 27
    by_instance: dict[str, dict[str, object]] = {}
    for path in TRANSPATH:
        inst = read_transpath_xml(path)
        assert inst.occupied.shape == inst.heatmap.shape == (64, 64)
        assert not inst.occupied[inst.start_rc] and not inst.occupied[inst.goal_rc]
        by_instance.setdefault(path.stem.rsplit("_", 1)[0], {})[inst.heatmap_kind] = inst
    assert len(by_instance) == 9
    for name, kinds in by_instance.items():
        assert set(kinds) == {"cost_to_go", "correction_factor", "path_probability"}, name
        h, k, f = kinds["cost_to_go"], kinds["correction_factor"], kinds["path_probability"]
        for other in (k, f):
            np.testing.assert_array_equal(other.occupied, h.occupied)
            assert (other.start_rc, other.goal_rc) == (h.start_rc, h.goal_rc)
        # TransPath's cost-to-go allows corner cutting; values are stored with 6 significant digits.
        ctg = cost_to_go_grid(h.occupied, h.goal_rc, corner_cutting=True)
        reach = np.isfinite(ctg)
        np.testing.assert_allclose(h.heatmap[reach], ctg[reach], atol=1e-3, err_msg=name)
        assert (h.heatmap[h.occupied] == 0.0).all()
        path = astar_grid(h.occupied, h.start_rc, h.goal_rc, corner_cutting=True)
        assert path.cost == pytest.approx(h.heatmap[h.start_rc], abs=1e-3)
        # Without corner cutting the task can only get longer.
        strict = astar_grid(h.occupied, h.start_rc, h.goal_rc)
        assert strict is None or strict.cost >= path.cost - 1e-9
        # Correction factor = octile distance / cost-to-go.
        rr, cc = np.nonzero(reach & (ctg > 0))
        dr, dc = np.abs(rr - h.goal_rc[0]), np.abs(cc - h.goal_rc[1])
        octile = dr + dc + (SQRT2 - 2) * np.minimum(dr, dc)
        np.testing.assert_allclose(k.heatmap[rr, cc], octile / ctg[rr, cc], atol=1e-4, err_msg=name)
        assert f.heatmap.min() >= 0.0 and f.heatmap.max() == 1.0
        assert f.heatmap[h.start_rc] >= 0.7 and f.heatmap[h.goal_rc] >= 0.7


def test_read_movingai_map_characters(tmp_path):
    p = tmp_path / "tiny.map"
    p.write_text("type octile\nheight 2\nwidth 4\nmap\n.GS@\nOTW.\n")
    m = read_movingai_map(p)
    assert m.name == "tiny.map"
    np.testing.assert_array_equal(m.occupied, [[False, False, False, True], [True, True, True, False]])


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("type octile\nheight 2\nwidth 3\nmap\n...\n..\n", "row 1"),
        ("type octile\nheight 3\nwidth 2\nmap\n..\n..\n", "height 3"),
        ("type octile\nheight 1\nwidth 2\nmap\n.x\n", "unknown"),
        ("type octile\nwidth 2\nmap\n..\n", "height"),
        ("type octile\nheight 1\nwidth 2\n", "'map'"),
    ],
)
def test_read_movingai_map_rejects_malformed(tmp_path, text, fragment):
    p = tmp_path / "bad.map"
    p.write_text(text)
    with pytest.raises(InputError, match=fragment):
        read_movingai_map(p)


def test_read_movingai_scen_and_errors(tmp_path):
    good = tmp_path / "a.map.scen"
    good.write_text("version 1\n3\ta.map\t8\t6\t1\t2\t5\t4\t5.65685425\n\n")
    (row,) = read_movingai_scen(good)
    assert row == MovingAIScenario(3, "a.map", 8, 6, (1, 2), (5, 4), 5.65685425)
    assert row.start_rc == (2, 1) and row.goal_rc == (4, 5)
    bad = tmp_path / "b.map.scen"
    bad.write_text("3\ta.map\t8\t6\t1\t2\t5\t4\t5.6\n")
    with pytest.raises(InputError, match="version"):
        read_movingai_scen(bad)
    bad.write_text("version 1\n3\ta.map\t8\t6\t1\t2\t5\t4\n")
    with pytest.raises(InputError, match="line 2"):
        read_movingai_scen(bad)
    with pytest.raises(InputError, match="not found"):
        read_movingai_map(tmp_path / "missing.map")


def test_read_transpath_xml_small_and_errors(tmp_path):
    p = tmp_path / "tiny_h.xml"
    p.write_text(
        "<root><map><startx>0</startx><starty>1</starty><goalx>2</goalx><goaly>0</goaly>"
        "<width>3</width><height>2</height><grid><row>0 1 0</row><row>0 0 0</row></grid></map>"
        "<heatmap><width>3</width><height>2</height><grid><row>3 0 0</row><row>2.4 1.4 1</row></grid>"
        "</heatmap></root>"
    )
    inst = read_transpath_xml(p)
    assert inst.start_rc == (1, 0) and inst.goal_rc == (0, 2)
    assert inst.heatmap_kind == "cost_to_go"
    np.testing.assert_array_equal(inst.occupied, [[False, True, False], [False, False, False]])
    assert inst.heatmap[1, 0] == 2.4
    p.write_text(p.read_text().replace("<row>0 1 0</row>", "<row>0 2 0</row>"))
    with pytest.raises(InputError, match="only 0 and 1"):
        read_transpath_xml(p)
    p.write_text("<root><map>")
    with pytest.raises(InputError, match="invalid XML"):
        read_transpath_xml(p)
