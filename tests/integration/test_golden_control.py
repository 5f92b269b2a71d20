"""The controller flies as recorded: golden flights of ``scripts/golden_control.py`` again, to 1e-9.

``tests/golden/<set>.json`` holds the records of the golden sets (the paper campaign, the walker sweep, the
8/16-follower runs), flown on the stored plans of ``tests/golden/plans``. The default run re-flies a small subset
(a static scene, a standing person, a scene with walkers, a walker at 1.4 m/s); the slow test every recorded set.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.golden_script import golden_control as golden

REPO = Path(__file__).resolve().parents[2]
GOLDEN = REPO / "tests" / "golden"

SUBSET = {
    "paper_astar": [
        {"scenario": "E1_A", "run": 0},
        {"scenario": "E6_A", "run": 1},
        {"scenario": "E7_B", "run": 2},
    ],
    "paper_diffusion": [{"scenario": "E6_A", "run": 0}],
    "paper_fpv": [{"scenario": "E3_A", "run": 0}],
    "walkers": [{"scenario": "E8_B", "speed_m_s": 1.4, "run": 0}],
}


def _golden_rows(set_name: str) -> list[dict]:
    return json.loads((GOLDEN / f"{set_name}.json").read_text())["runs"]


def _selected(keys: dict, wanted: list[dict]) -> bool:
    return any(all(keys.get(k) == v for k, v in w.items()) for w in wanted)


@pytest.mark.parametrize("set_name", sorted(SUBSET))
def test_golden_subset_flies_as_recorded(set_name):
    wanted = SUBSET[set_name]
    rows = golden.fly_set(set_name, {w["scenario"] for w in wanted}, lambda keys: _selected(keys, wanted))
    assert len(rows) == len(wanted)
    assert golden.compare_rows(_golden_rows(set_name), rows, 1e-9) == []


def test_comparison_sees_a_moved_trajectory():
    row = _golden_rows("paper_astar")[0]
    moved = json.loads(json.dumps(row))
    moved["digest"]["sum_setpoints_m"] += 1e-6 * abs(moved["digest"]["sum_setpoints_m"])
    assert golden.compare_rows([row], [row]) == []
    assert len(golden.compare_rows([row], [moved])) == 1


@pytest.mark.slow
@pytest.mark.parametrize("set_name", [s for s in golden.SETS if (GOLDEN / f"{s}.json").exists()])
def test_every_golden_set_flies_as_recorded(set_name):
    assert golden.compare_rows(_golden_rows(set_name), golden.fly_set(set_name), 1e-9) == []
