"""Every drone keeps Table I's 0.30 m from a standing person (body to body) on the paper campaign's plans.

Flown as ``scripts/golden_control.py``'s ``paper_astar`` set flies them (stored A* plans, campaign settings, the
campaign's seeds). Before follower targets kept a person's protective separation, a follower's body came within
0.242 and 0.254 m of E6_A's person in these runs (only the obstacle clearance of 0.15 m, centre to surface,
was a hard bound on a follower's target; the soft link's push kept it farther most of the time).
"""

from __future__ import annotations

import pytest

from impedance_diffusion.flight.loop import fly
from impedance_diffusion.retrieval.database import default_parameter_table
from tests.golden_script import golden_control as golden

PERSON_CLEARANCE_M = 0.30  # Table I's human min_clearance_m, body surface to body surface


@pytest.mark.parametrize(("scene", "run"), [("E6_A", 0), ("E6_A", 3)])
def test_no_drone_comes_within_the_person_clearance_of_a_standing_person(scene, run):
    _, scenario, path, rng, replanner = next(
        flight for flight in golden.runs_of("paper_astar", {scene}) if flight[0]["run"] == run
    )
    assert not any(o.motion for o in scenario.obstacles if o.kind == "human")  # standing people only
    result = fly(
        scenario,
        path,
        default_parameter_table(),
        golden.campaign_flight_config(),
        rng=rng,
        replanner=replanner,
    )
    assert result.success and result.metrics["collisions"] == 0
    assert result.metrics["min_clearance_m"]["human"] >= PERSON_CLEARANCE_M
