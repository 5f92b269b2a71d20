"""Followers hold their slots en route: outside every deflection radius a follower is within 0.15 m of its slot.

Flown as ``scripts/golden_control.py``'s ``paper_astar`` set flies them (stored A* plans, campaign settings, the
campaign's seeds), with the drone--obstacle push evaluated where the followers' drones fly their targets and its
return led (``ObstacleImpedanceConfig.at_flown_slot`` and ``lead_return``, off by default: see
``docs/benchmarks.md``). Evaluated at the targets, a tracking lag ahead of the drones, the push moved E6_A's upper
follower 0.41 m off its slot (the person and the first pole) while its drone was still outside both deflection
radii (``formation_error_max_en_route_m`` 0.413 m in run 0), and E5_B's 0.17 m in run 1.
"""

from __future__ import annotations

import pytest

from impedance_diffusion.flight.loop import fly
from impedance_diffusion.retrieval.database import default_parameter_table
from tests.golden_script import golden_control as golden

EN_ROUTE_BOUND_M = 0.15  # issue 20: followers on their slots outside the deflection radii


@pytest.mark.parametrize(("scene", "run"), [("E6_A", 0), ("E5_B", 1)])
def test_a_follower_outside_every_deflection_radius_stays_on_its_slot(scene, run):
    _, scenario, path, rng, replanner = next(
        flight for flight in golden.runs_of("paper_astar", {scene}) if flight[0]["run"] == run
    )
    result = fly(
        scenario,
        path,
        default_parameter_table(),
        golden.campaign_flight_config(flown_slot_push=True),
        rng=rng,
        replanner=replanner,
    )
    m = result.metrics
    assert result.success and m["collisions"] == 0
    assert m["formation_error_max_en_route_m"] <= EN_ROUTE_BOUND_M
