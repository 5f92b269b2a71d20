"""The leader's space-time plan among people keeps every drone 0.30 m from every person (``PeopleConfig.space_time``).

Flown as ``scripts/golden_control.py``'s walker sweep flies them (stored A* plans, campaign settings, its seeds).
Without the plan, E8_B's swarm yields along the strip between the two lanes, ahead of the walkers, to the lanes'
end and the wall, where a follower passes 0.21 m from a person turning back (run 0); E8_A's leader is herded to
the wall (0.26 m).
"""

from __future__ import annotations

import numpy as np
import pytest

from impedance_diffusion.flight.loop import fly
from impedance_diffusion.flight.metrics import distances_over_time
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.world.obstacle_field import ObstacleField
from tests.golden_script import golden_control as golden

PERSON_GAP_M = 0.30  # Table I's person clearance, body to body (issue 20)


def _person_gap_m(scene: str, speed_m_s: float, run: int, space_time: bool) -> tuple[object, float]:
    keys, scenario, path, rng, replanner = next(
        f for f in golden.runs_of("walkers", {scene}) if f[0]["speed_m_s"] == speed_m_s and f[0]["run"] == run
    )
    config = golden.campaign_flight_config(space_time=space_time)
    result = fly(scenario, path, default_parameter_table(), config, rng=rng, replanner=replanner)
    people = [i for i, o in enumerate(scenario.obstacles) if o.kind == "human"]
    gaps = distances_over_time(result.log, ObstacleField(scenario.obstacles))[..., people]
    return result, float(np.min(gaps)) - config.simulator.drone_radius_m


@pytest.mark.parametrize(("scene", "speed_m_s", "run"), [("E8_B", 0.35, 0), ("E8_A", 0.35, 0)])
def test_every_drone_keeps_the_person_clearance_with_the_space_time_plan(scene, speed_m_s, run):
    result, gap = _person_gap_m(scene, speed_m_s, run, space_time=True)
    assert result.success and result.collisions == []
    assert gap >= PERSON_GAP_M
    _, without = _person_gap_m(scene, speed_m_s, run, space_time=False)
    assert without < PERSON_GAP_M  # the yields alone come closer
