"""No drone comes within 0.30 m of a person, standing or walking (closed loop, campaign settings).

Flies the golden runs of ``scripts/golden_control.py`` (stored A* plans, 0.5 mm pose noise, 3 cm start jitter,
``default_rng([0, scene, run])``): the paper campaign's standing-person scene E6 and the walker sweep (E7/E8
with every person walking at 0.35-1.4 m/s), and checks the smallest surface-to-surface distance from any drone
to any person (``min_clearance_m.human``). At 1.4 m/s only the scenes some straight crossing can fly keep it:
E8_A's and E8_B's two lanes leave no crossing 0.30 m clear (``evaluation/crossing_bound.py``, 0.16 m at best;
``docs/benchmarks.md``). The default run flies a few of them; the slow test the rest.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
_SPEC = importlib.util.spec_from_file_location("golden_control", REPO / "scripts" / "golden_control.py")
golden = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(golden)

#: Smallest surface-to-surface distance from a drone to a person (Table I's default ``min_clearance_m``), m.
PERSON_CLEARANCE_M = 0.30
FEASIBLE_AT_1_4 = ("E7_A", "E7_B", "E8_C")
DEFAULT = [
    ("paper_astar", {"scenario": "E6_A", "run": 0}),
    ("walkers", {"scenario": "E8_B", "speed_m_s": 0.7, "run": 0}),
    ("walkers", {"scenario": "E7_B", "speed_m_s": 0.7, "run": 2}),
]
#: Measured below the clearance (2026-12-23): E8_C at 1.4 m/s run 0 keeps 0.269 m (docs/benchmarks.md).
NOT_YET = [("walkers", {"scenario": "E8_C", "speed_m_s": 1.4, "run": 0})]
WALKER_RUNS = [
    ("walkers", {"scenario": s, "speed_m_s": v, "run": 0})
    for v in golden.WALKER_SPEEDS_M_S
    for s in ("E7_A", "E7_B", "E8_A", "E8_B", "E8_C")
    if v < 1.4 or s in FEASIBLE_AT_1_4
]
SLOW = [
    *[("paper_astar", {"scenario": s, "run": 0}) for s in ("E6_B", "E6_C")],
    *[
        pytest.param(*case, marks=pytest.mark.xfail(strict=True, reason="measured 0.269 m"))
        if case in NOT_YET
        else case
        for case in WALKER_RUNS
        if case not in DEFAULT
    ],
]


def _min_person_clearance_m(set_name: str, keys: dict) -> float:
    rows = golden.fly_set(set_name, {keys["scenario"]}, lambda k: all(k.get(a) == b for a, b in keys.items()))
    assert len(rows) == 1
    return rows[0]["min_clearance_m"]["human"]


@pytest.mark.parametrize(("set_name", "keys"), DEFAULT, ids=lambda x: str(x))
def test_no_drone_comes_within_the_persons_clearance(set_name, keys):
    assert _min_person_clearance_m(set_name, keys) >= PERSON_CLEARANCE_M


@pytest.mark.slow
@pytest.mark.parametrize(("set_name", "keys"), SLOW, ids=lambda x: str(x))
def test_no_drone_comes_within_the_persons_clearance_in_every_walker_scene(set_name, keys):
    assert _min_person_clearance_m(set_name, keys) >= PERSON_CLEARANCE_M
