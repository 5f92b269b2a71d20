"""Closed-loop flights among walking people: never touched, slow near people, cruise in open space."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from impedance_diffusion.control.people.lane_slots import LaneSlotConfig
from impedance_diffusion.flight.loop import FlightConfig, fly
from impedance_diffusion.flight.metrics import distances_over_time
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.sim.simulator import SimulatedBackend
from impedance_diffusion.world.obstacle_field import ObstacleField
from impedance_diffusion.world.scenario import Arena, Motion, Obstacle, Scenario, SwarmSettings

ARENA = Arena(4.0, 6.0, 1.0)
PATH_Y_M = 3.0
CONFIG = FlightConfig(max_time_s=25.0, write_plots=False, write_animation=False)


def _scenario(obstacles: tuple[Obstacle, ...], name: str) -> Scenario:
    return Scenario(name, ARENA, obstacles, (0.5, PATH_Y_M), (3.5, PATH_Y_M), SwarmSettings(num_followers=2))


def _crossing(speed_m_s: float, arrival_s: float) -> Scenario:
    """A person walking straight down across the path at x = 2 m, on it about ``arrival_s`` after the start."""
    y0 = min(PATH_Y_M + speed_m_s * arrival_s, ARENA.height_m - 0.3)
    person = Obstacle(
        "person",
        "human",
        2.0,
        y0,
        radius_m=0.25,
        motion=Motion(((2.0, 0.3),), speed_m_s, loop=False),
    )
    return _scenario((person,), f"crossing_{speed_m_s}")


#: Crossings timed so that without the people layer the swarm touches the person (all but (1.0, 1.2)).
CROSSINGS = [(0.7, 2.0), (1.0, 1.2), (1.0, 1.9), (1.4, 1.3), (1.4, 2.0), (1.4, 2.6)]


@pytest.mark.parametrize(("speed_m_s", "arrival_s"), CROSSINGS)
def test_a_person_crossing_the_path_is_never_touched(speed_m_s, arrival_s):
    sc = _crossing(speed_m_s, arrival_s)
    path = np.array([sc.start_m, sc.goal_m])
    result = fly(sc, path, default_parameter_table(), CONFIG, rng=np.random.default_rng(1))
    assert result.collisions == []
    gap = distances_over_time(result.log, ObstacleField(sc.obstacles)) - CONFIG.simulator.drone_radius_m
    assert gap.min() > 0.05  # every drone's body stays clear of the person's
    assert result.log.pos_m[-1, 0, 0] > 3.0  # and the leader went on past the person's walk


def test_yields_are_counted_in_the_metrics():
    sc = _crossing(1.4, 2.0)
    path = np.array([sc.start_m, sc.goal_m])
    result = fly(sc, path, default_parameter_table(), CONFIG, rng=np.random.default_rng(1))
    m = result.metrics
    assert m["yields"] >= 1 and m["yield_time_s"] > 0.0  # the person walks into the swarm's way
    assert m["yield_time_s"] < m["flight_time_s"] * 3  # at most every drone, all the time
    open_flight = fly(_scenario((), "open"), path, default_parameter_table(), CONFIG)
    assert open_flight.metrics["yields"] == 0 and open_flight.metrics["yield_time_s"] == 0.0


def test_without_the_people_layer_the_same_crossing_is_a_contact():
    sc = _crossing(1.4, 2.0)
    ctl = replace(CONFIG.controller, people=replace(CONFIG.controller.people, enabled=False))
    cfg = replace(CONFIG, controller=ctl)
    result = fly(sc, np.array([sc.start_m, sc.goal_m]), default_parameter_table(), cfg)
    assert result.collisions  # the test above is not vacuous


def _with_people(**changes) -> FlightConfig:
    return replace(
        CONFIG, controller=replace(CONFIG.controller, people=replace(CONFIG.controller.people, **changes))
    )


@pytest.mark.parametrize("planned", [True, False], ids=["space_time_plan", "yields"])
def test_the_approach_speed_limit_holds_near_a_person(planned):
    """A standing person 0.5 m beside the path: within the 1 m speed-limit radius every drone approaches the
    person at no more than the class's 0.6 m/s (with the space-time plan, whose command the drone flies
    late, too: 0.78 m/s before its approach limit), and passing beside the person is not slowed."""
    person = Obstacle("person", "human", 2.4, PATH_Y_M + 0.75, radius_m=0.25)  # 0.5 m beside the path
    sc = _scenario((person,), "standing_person")
    table = default_parameter_table()
    config = CONFIG.with_people_plan(planned)
    result = fly(sc, np.array([sc.start_m, sc.goal_m]), table, config, rng=np.random.default_rng(0))
    assert result.collisions == []
    human = table.for_class("human")
    field_ = ObstacleField(sc.obstacles)
    dist, normal = field_.query_batched(result.log.pos_m[..., :2], result.log.obstacle_xy_m)
    inside = dist[..., 0] < human.speed_limit_radius_m  # (T, N)
    vel = result.log.vel_m_s[..., :2]
    approach = -(vel * normal[..., 0, :]).sum(axis=-1)  # velocity component towards the person
    speed = result.log.speeds_m_s()
    assert inside[:, 0].any() and inside[:, 1:].any()
    assert approach[inside].max() <= human.max_speed_near_m_s + 0.1
    assert speed[inside].max() <= CONFIG.controller.people.yield_speed_m_s + 0.1
    assert speed[inside].max() > human.max_speed_near_m_s + 0.2  # passing beside the person is not slowed


def _lane_near_the_goal(speed_m_s: float) -> Scenario:
    """E8_A's geometry in a 3.5 m arena: a walker's lane 0.5 m before the goal, across the path."""
    motion = Motion(((2.3, 2.9),), speed_m_s, loop=True)
    walker = Obstacle("walker", "human", 2.3, 0.6, radius_m=0.25, motion=motion)
    arena = Arena(3.5, 3.5, 1.0)
    return Scenario(
        "lane_at_goal", arena, (walker,), (0.7, 1.75), (2.8, 1.75), SwarmSettings(num_followers=2)
    )


def test_goal_slots_turn_clear_of_a_walkers_lane_and_the_swarm_settles():
    sc = _lane_near_the_goal(0.7)
    path = np.array([sc.start_m, sc.goal_m])
    cfg = replace(CONFIG, max_time_s=40.0)
    result = fly(sc, path, default_parameter_table(), cfg, rng=np.random.default_rng(2))
    assert result.success, result.metrics["failed_drones"]
    final = result.log.pos_m[-1, 1:, :2]
    assert (final[:, 0] > sc.goal_m[0]).all()  # the followers settled beyond the goal, away from the lane
    assert (np.abs(final[:, 0] - 2.3) - 0.25 >= 0.4).all()
    no_turn = replace(
        cfg.controller, people=replace(cfg.controller.people, lane_slots=LaneSlotConfig(enabled=False))
    )
    assigned = fly(
        sc, path, default_parameter_table(), replace(cfg, controller=no_turn), rng=np.random.default_rng(2)
    )
    assert assigned.success, assigned.metrics["failed_drones"]  # the goal slots alone keep clear of the lane
    final = assigned.log.pos_m[-1, 1:, :2]
    assert (np.abs(final[:, 0] - 2.3) - 0.25 >= 0.4).all()
    off = replace(no_turn, slot_assignment=replace(no_turn.slot_assignment, enabled=False))
    before = fly(
        sc, path, default_parameter_table(), replace(cfg, controller=off), rng=np.random.default_rng(2)
    )
    final = before.log.pos_m[-1, 1:, :2]
    # with the paper's slots a follower settles in the walker's way (the yields keep it off the person)
    assert (np.abs(final[:, 0] - 2.3) - 0.25 < 0.4).any()


def test_an_open_flight_cruises_at_the_papers_speed():
    sc = _scenario((), "open")
    result = fly(sc, np.array([sc.start_m, sc.goal_m]), default_parameter_table(), CONFIG)
    leader = result.log.speeds_m_s()[:, 0]
    x = result.log.pos_m[:, 0, 0]
    cruise = leader[(x > 1.2) & (x < 2.8)]  # away from the start and the final approach
    assert cruise.size > 10
    assert 1.0 <= float(np.median(cruise)) <= 1.2
    assert float(cruise.max()) <= 1.25


def test_the_simulator_walks_people_on_their_schedule():
    motion = Motion(((1.0, 2.0), (1.0, 3.0)), 1.0, loop=False, leg_speeds_m_s=(0.5, 1.0), pauses_s=(1.0, 0.0))
    walker = Obstacle("walker", "human", 1.0, 1.0, radius_m=0.25, motion=motion)
    sim = SimulatedBackend(_scenario((walker,), "schedule"), 3)
    sim.reset(np.array([[0.5, 2.0, 1.0], [0.3, 2.3, 1.0], [0.3, 1.7, 1.0]]))
    seen = {}
    for _ in range(24 * 5):
        seen[round(sim.now_s(), 3)] = sim.read_obstacle_positions()[0].copy()
        sim.advance(1 / 24)
    expected = {
        0.0: (1.0, 1.0),
        1.0: (1.0, 1.5),
        2.0: (1.0, 2.0),
        2.5: (1.0, 2.0),
        3.5: (1.0, 2.5),
        4.5: (1.0, 3.0),
    }
    for t, xy in expected.items():
        np.testing.assert_allclose(seen[t], xy, atol=1e-6, err_msg=f"t={t}")


#: The diffusion planner's plan of E7_B (recorded): it passes 0.2 m beside the chair's top edge.
E7_B_DIFFUSION_PATH = [
    [0.7, 1.75], [0.803, 1.773], [0.909, 1.777], [1.015, 1.789], [1.117, 1.819], [1.216, 1.859],
    [1.313, 1.903], [1.404, 1.958], [1.496, 2.013], [1.596, 2.047], [1.703, 2.051], [1.809, 2.051],
    [1.913, 2.029], [2.007, 1.979], [2.094, 1.918], [2.179, 1.853], [2.275, 1.808], [2.377, 1.778],
    [2.484, 1.777], [2.591, 1.777], [2.697, 1.773], [2.8, 1.75],
]  # fmt: skip


@pytest.mark.parametrize(
    ("planner", "speed_m_s", "run", "min_gap_m"),
    # the diffusion case keeps 0.02 m since the approach limit no longer pushes the leader onto a standing
    # obstacle (before: 0.096 m in this run, but 3 leader contacts with a pole in the P2 campaign's E6_A)
    [("diffusion", 1.0, 1, 0.01), ("astar", 0.7, 2, 0.05)],
)
def test_a_leader_yielding_beside_a_chair_never_touches_it(planner, speed_m_s, run, min_gap_m):
    """E7_B: the leader yields to the walker (who turns back at the lane's end) right past the chair's corner;
    its yields keep their stopping trajectories clear of the chair (the diffusion case: before, its momentum
    carried it onto the chair) and its setpoint out of the chair's clearance (the A* case: before, it
    followed a reference inside the chair along the chair's side)."""
    from impedance_diffusion.evaluation.campaign import CampaignConfig
    from impedance_diffusion.world.scenario_io import load_scenario

    sc = load_scenario(Path(__file__).resolve().parents[2] / "scenarios" / "paper" / "e7_b.yaml")
    sc = replace(
        sc,
        obstacles=tuple(
            o if o.motion is None else replace(o, motion=replace(o.motion, speed_m_s=speed_m_s))
            for o in sc.obstacles
        ),
    )
    campaign = CampaignConfig()
    cfg = replace(
        campaign.flight,
        start_jitter_m=campaign.start_jitter_m,
        simulator=replace(campaign.flight.simulator, pose_noise_m=campaign.pose_noise_m),
        write_plots=False,
        write_animation=False,
    )
    if planner == "astar":
        from impedance_diffusion.planning.scenario_planning import make_planner, plan_on_scenario

        path = plan_on_scenario(make_planner("astar"), sc).path_m
    else:
        path = np.array(E7_B_DIFFUSION_PATH)
    result = fly(sc, path, default_parameter_table(), cfg, rng=np.random.default_rng([0, 1, run]))
    assert result.collisions == []
    field = ObstacleField(sc.obstacles)
    gap = distances_over_time(result.log, field) - cfg.simulator.drone_radius_m
    chair = field.kinds.index("chair")
    assert gap[:, :, chair].min() > min_gap_m
    assert result.success


def _lane_walker(x_m: float, speed_m_s: float) -> Scenario:
    """A person walking back and forth across the path at ``x_m`` (y from 4.6 m to 1.4 m and back)."""
    person = Obstacle(
        "person", "human", x_m, 4.6, radius_m=0.25, motion=Motion(((x_m, 1.4),), speed_m_s, loop=True)
    )
    return Scenario(
        "lane", ARENA, (person,), (0.5, PATH_Y_M), (3.4, PATH_Y_M), SwarmSettings(num_followers=2)
    )


def _gap_acceptance(enabled: bool) -> FlightConfig:
    people = CONFIG.controller.people
    people = replace(people, gap_acceptance=replace(people.gap_acceptance, enabled=enabled))
    return replace(CONFIG, max_time_s=40.0, controller=replace(CONFIG.controller, people=people))


def test_followers_cross_a_fast_walkers_lane_in_a_gap_and_arrive():
    sc = _lane_walker(2.4, 1.4)  # the goal 1.0 m past the lane: the followers cross after the leader
    path = np.array([sc.start_m, sc.goal_m])
    result = fly(sc, path, default_parameter_table(), _gap_acceptance(True), rng=np.random.default_rng(0))
    assert result.success, result.metrics["failure_reason"]
    assert result.collisions == []
    gap = distances_over_time(result.log, ObstacleField(sc.obstacles)) - CONFIG.simulator.drone_radius_m
    assert gap.min() > 0.15  # every drone waited outside the lane and crossed with room to spare
    assert (result.log.pos_m[-1, 1:, 0] > 2.4 + 0.55).all()  # both followers are past the walker's band


def test_without_gap_acceptance_the_swarm_does_not_get_across_e7_bs_lane_at_1_4_m_s():
    """The walker sweep's E7_B at 1.4 m/s (its stored A* plan, seed 0): with gap acceptance the swarm waits and
    crosses in a gap; the yields alone never get it across before the time limit (all five seeds of the sweep
    time out without it)."""
    from tests.golden_script import golden_control as golden

    def e7_b_run_0():
        """(scenario, plan, rng) of the sweep's E7_B at 1.4 m/s, seed 0, afresh."""
        for keys, scenario, path, rng, _ in golden.runs_of("walkers", {"E7_B"}):
            if keys["speed_m_s"] == 1.4 and keys["run"] == 0:
                return scenario, path, rng
        raise AssertionError("the sweep has no E7_B at 1.4 m/s")

    cfg = golden.campaign_flight_config()
    scenario, path, rng = e7_b_run_0()
    crossed = fly(scenario, path, default_parameter_table(), cfg, rng=rng)
    assert crossed.success and crossed.collisions == []
    off = _gap_acceptance(False).controller.people
    without = replace(cfg, controller=replace(cfg.controller, people=off))
    scenario, path, rng = e7_b_run_0()
    stuck = fly(scenario, path, default_parameter_table(), without, rng=rng)
    assert stuck.failure_reason == "timeout" and stuck.collisions == []


