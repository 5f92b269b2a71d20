"""A person who walks onto the way and stays there: the swarm re-plans round them and arrives."""

from __future__ import annotations

import numpy as np

from impedance_diffusion.flight.loop import FlightConfig, fly
from impedance_diffusion.planning.scenario_planning import (
    ScenarioAStarPlanner,
    plan_on_scenario,
    replan_on_snapshot,
)
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.world.scenario import Arena, Motion, Obstacle, Scenario, SwarmSettings

# walks down to the middle of the straight way (1.9, 1.75) and stands there from t = 2.4 s on
BLOCKER = Obstacle(
    "person", "human", 1.9, 3.2, radius_m=0.25, height_m=1.75, motion=Motion(((1.9, 1.75),), 0.6, False)
)
SCENE = Scenario("blocked", Arena(3.5, 3.5, 1.0), (BLOCKER,), (0.6, 1.75), (3.0, 1.75), SwarmSettings(2))
TABLE = default_parameter_table()
#: Without the leader's space-time plan among people, which flies round the person without a re-plan (below).
QUIET = FlightConfig(write_plots=False, write_animation=False, max_time_s=30.0).with_people_plan(False)


def _plan():
    # planned at t = 0, when the person is still off the way: the straight line
    return plan_on_scenario(ScenarioAStarPlanner(), SCENE).path_m


def test_without_replanning_the_swarm_waits_in_front_of_the_person():
    result = fly(SCENE, _plan(), TABLE, QUIET)
    assert not result.success and result.collisions == []
    assert result.metrics["replans"] == 0 and result.metrics["replan_events"] == []
    leader_end = result.log.pos_m[-1, 0, :2]
    assert np.linalg.norm(leader_end - np.array(SCENE.goal_m)) > 1.0  # never got past


def test_the_space_time_plan_flies_round_the_standing_person_without_a_replan():
    result = fly(SCENE, _plan(), TABLE, QUIET.with_people_plan(True))
    assert result.success, result.failure_reason
    assert result.collisions == [] and result.metrics["replans"] == 0
    assert result.metrics["min_clearance_m"]["human"] >= 0.30


def test_the_swarm_replans_round_the_person_and_arrives_without_contact():
    result = fly(SCENE, _plan(), TABLE, QUIET, replanner=replan_on_snapshot)
    assert result.success, result.failure_reason
    assert result.collisions == []
    replans = result.metrics["replan_events"]
    assert (
        result.metrics["replans"] == len(replans) == 1
        and replans[0]["ok"]
        and replans[0]["blocker"] == "person"
    )
    assert replans[0]["t_s"] > 2.4  # only once the person stands in the way
    # the new way keeps clear of the standing person: every drone stays outside their body plus 0.1 m
    after = result.log.t_s >= replans[0]["t_s"]
    gaps = np.linalg.norm(result.log.pos_m[after, :, :2] - np.array([1.9, 1.75]), axis=2)
    assert gaps.min() > 0.25 + 0.1
