"""Closed-loop flights on the embedded simulator, their output files, and a small campaign."""

import json
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest
import yaml

from impedance_diffusion.control.apf import APFConfig
from impedance_diffusion.control.clearances import Clearances
from impedance_diffusion.control.controller import ControllerConfig
from impedance_diffusion.control.obstacle_impedance import ObstacleImpedanceConfig
from impedance_diffusion.evaluation.campaign import (
    CampaignConfig,
    load_campaign_entries,
    run_campaign,
)
from impedance_diffusion.flight.loop import FlightConfig, fly
from impedance_diffusion.planning.scenario_planning import ScenarioAStarPlanner, plan_on_scenario
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.retrieval.parameters import ImpedanceParameters, LinkImpedance, ParameterTable
from impedance_diffusion.sim.simulator import SimulatorConfig
from impedance_diffusion.world.scenario import Arena, Motion, Obstacle, Scenario, SwarmSettings
from impedance_diffusion.world.scenario_io import save_scenario

TABLE_I = {  # class: drone-drone (m, k, d), drone-obstacle (m, k, d), separation, deflection, tolerance
    "cylinder": ((1, 7, 3), (1, 9, 5), 0.5, 0.65, 0.3),
    "chair": ((1, 7, 3), (0.8, 10, 5.5), 0.5, 0.8, 0.4),
    "trolley": ((0.8, 7, 3), (0.8, 5, 3), 0.55, 1.2, 0.5),
    "gate": ((1, 7, 3), (1.2, 8, 5), 0.4, 0.45, 0.5),
    "human": ((5, 1, 2), (1, 16, 4), 0.55, 1.0, 0.5),
}
QUIET = FlightConfig(write_plots=False, write_animation=False, max_time_s=30.0)


def table() -> ParameterTable:
    return ParameterTable(
        {
            k: ImpedanceParameters(LinkImpedance(*dd), LinkImpedance(*do), s, d, t, soft=k == "human")
            for k, (dd, do, s, d, t) in TABLE_I.items()
        }
    )


def open_scenario(num_followers=2) -> Scenario:
    return Scenario("open", Arena(3.5, 3.5, 1.0), (), (0.7, 1.75), (2.8, 1.75), SwarmSettings(num_followers))


def cluttered_scenario() -> Scenario:
    obstacles = (
        Obstacle("gate", "gate", 1.35, 1.75, opening_m=0.8, post_radius_m=0.05, height_m=1.6),
        Obstacle("pole", "cylinder", 2.15, 1.6, radius_m=0.1, height_m=2.0),
        Obstacle("person", "human", 2.3, 2.6, radius_m=0.25, height_m=1.75),
    )
    return Scenario("clutter", Arena(3.5, 3.5, 1.0), obstacles, (0.7, 1.75), (2.9, 1.9))


def test_open_flight_reaches_goal_and_writes_every_output(tmp_path):
    sc = open_scenario()
    cfg = FlightConfig(max_time_s=30.0, animation_max_frames=8)
    result = fly(sc, np.array([sc.start_m, sc.goal_m]), table(), cfg, out_dir=tmp_path)
    assert result.success and result.failure_reason is None
    # 2.1 m at the APF's cruise speed (1.1 m/s), plus the final approach
    assert 1.9 < result.time_to_goal_s < 10.0
    assert set(result.files) == {"trajectory", "metrics", "top_view", "time_series", "animation"}
    lines = (tmp_path / "trajectory.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert header[:7] == [
        "t_s",
        "drone0_x_m",
        "drone0_y_m",
        "drone0_z_m",
        "drone0_vx_m_s",
        "drone0_vy_m_s",
        "drone0_vz_m_s",
    ]
    assert len(header) == 1 + 3 * 6 and len(lines) == 1 + result.log.num_steps
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    for key in (
        "success",
        "failure_reason",
        "time_to_goal_s",
        "collisions",
        "min_clearance_m",
        "min_inter_drone_m",
        "follower_speed_near_m_s",
        "formation_error_rms_m",
        "max_deflection_m",
    ):
        assert key in metrics
    assert metrics["min_inter_drone_m"] > 0.3
    assert metrics["formation_error_rms_m"] < 0.05  # followers keep their slots in open space
    assert len(imageio.mimread(tmp_path / "flight.gif")) == 8
    assert (tmp_path / "top_view.png").stat().st_size > 10_000


def test_cluttered_flight_is_collision_free_and_keeps_farther_from_the_human():
    sc = cluttered_scenario()
    result = fly(sc, plan_on_scenario(ScenarioAStarPlanner(), sc).path_m, table(), QUIET)
    m = result.metrics
    assert result.success and m["collisions"] == 0
    clearance = m["follower_min_clearance_m"]
    assert min(clearance.values()) > 0.05
    assert clearance["human"] > clearance["gate"]
    assert m["max_deflection_m"]["gate"] > 0.05  # followers were squeezed through the gate


def test_walking_human_switches_the_formation_link_and_releases_it():
    walker = Obstacle(
        "walker", "human", 1.8, 0.4, radius_m=0.25, motion=Motion(((1.8, 3.1),), 0.35, loop=False)
    )
    sc = Scenario("walk", Arena(3.5, 3.5, 1.0), (walker,), (0.6, 1.75), (2.9, 1.75))
    result = fly(sc, np.array([sc.start_m, sc.goal_m]), table(), QUIET)
    m = result.metrics
    assert result.success and m["collisions"] == 0
    assert 0.0 < m["human_mode_fraction"] < 1.0 and m["impedance_switches"] >= 2
    assert m["follower_min_clearance_m"]["human"] > 0.05


def test_goal_inside_the_safety_radius_is_reached_only_with_the_cap():
    pole = Obstacle("pole", "cylinder", 2.0, 1.75, radius_m=0.1)
    sc = Scenario(
        "near-goal", Arena(3.5, 3.5, 1.0), (pole,), (0.6, 1.75), (1.75, 1.75)
    )  # 0.15 m from the pole
    path = np.array([sc.start_m, sc.goal_m])
    assert fly(sc, path, table(), QUIET).success
    literal = ControllerConfig(
        apf=APFConfig(cap_safety_radius_at_goal=False, cap_safety_radius_at_path=False)
    )
    result = fly(
        sc,
        path,
        table(),
        FlightConfig(controller=literal, write_plots=False, write_animation=False, max_time_s=15.0),
    )
    assert result.failure_reason == "timeout"


def test_planned_narrow_passage_needs_the_path_cap():
    """E1_B's stored P1 plan threads the gap between the gate's post and the pole. The plain APF stalls there
    (repulsion from both sides balances the attraction); capping d_safe at the plan's clearance flies it."""
    from impedance_diffusion.world.scenario_io import load_scenario

    from ..conftest import PAPER_SCENARIOS

    sc = load_scenario(PAPER_SCENARIOS / "e1_b.yaml")
    path = np.load(Path(__file__).parents[1] / "golden" / "plans" / "diffusion.npz")["E1_B"]
    quiet = {"write_plots": False, "write_animation": False, "max_time_s": 20.0}
    capped = fly(sc, path, table(), FlightConfig(**quiet))
    assert capped.success and capped.metrics["collisions"] == 0
    plain = ControllerConfig(apf=APFConfig(cap_safety_radius_at_path=False))
    assert fly(sc, path, table(), FlightConfig(controller=plain, **quiet)).failure_reason == "timeout"


def test_a_plan_squeezing_between_a_pole_and_a_person_is_not_flown_through():
    """E6: a hand-drawn path through the 0.33 m gap between a pole and the standing person (no planner draws it:
    plans keep 0.35 m from people). Without the space-time plan the cap applies to hard obstacles only, so the
    person repels in full and the leader holds back instead of squeezing past (through the gap the body would
    pass within 0.1 m of the person); with it (`PeopleConfig.space_time`) the swarm flies round the person
    instead."""
    from impedance_diffusion.world.scenario_io import load_scenario

    from ..conftest import PAPER_SCENARIOS

    sc = load_scenario(PAPER_SCENARIOS / "e6_a.yaml")
    path = np.array(
        [(0.8, 1.75), (1.2, 1.75), (1.5, 1.9), (1.85, 2.17), (2.2, 1.95), (2.45, 1.75), (2.7, 1.75)]
    )
    quiet = FlightConfig(write_plots=False, write_animation=False, max_time_s=20.0)
    held = fly(sc, path, table(), quiet.with_people_plan(False))
    assert not held.success and held.metrics["collisions"] == 0
    assert held.metrics["min_clearance_m"]["human"] >= 0.25
    # with the shipped parameters: Table I gives no person clearance for the followers to keep
    round_ = fly(sc, path, default_parameter_table(), quiet.with_people_plan(True))
    assert round_.success and round_.metrics["collisions"] == 0
    assert round_.metrics["min_clearance_m"]["human"] >= 0.30


def test_timeout():
    sc = open_scenario()
    path = np.array([sc.start_m, sc.goal_m])
    short = FlightConfig(max_time_s=1.0, write_plots=False, write_animation=False)
    assert fly(sc, path, table(), short).failure_reason == "timeout"


def test_paper_literal_obstacle_impedance_gives_millimetre_pushes():
    sc = cluttered_scenario()
    # h = dt, no safety projection
    literal = ControllerConfig(obstacle_impedance=ObstacleImpedanceConfig(), clearances=Clearances(obstacle_m=0.0))
    result = fly(
        sc,
        plan_on_scenario(ScenarioAStarPlanner(), sc).path_m,
        table(),
        # on the A* path (the space-time plan among people would take the leader its own way past the person)
        FlightConfig(
            controller=literal, write_plots=False, write_animation=False, stop_on_collision=False
        ).with_people_plan(False),
    )
    assert 0.0 < max(result.metrics["max_deflection_m"].values()) < 0.03


def test_same_seed_same_bytes_with_noise_and_jitter(tmp_path):
    sc = cluttered_scenario()
    path = plan_on_scenario(ScenarioAStarPlanner(), sc).path_m
    cfg = FlightConfig(
        simulator=SimulatorConfig(pose_noise_m=0.001),
        start_jitter_m=0.03,
        write_plots=False,
        write_animation=False,
    )
    a = fly(sc, path, table(), cfg, out_dir=tmp_path / "a", rng=np.random.default_rng(7))
    b = fly(sc, path, table(), cfg, out_dir=tmp_path / "b", rng=np.random.default_rng(7))
    c = fly(sc, path, table(), cfg, out_dir=tmp_path / "c", rng=np.random.default_rng(8))
    text = (tmp_path / "a" / "trajectory.csv").read_bytes()
    assert text == (tmp_path / "b" / "trajectory.csv").read_bytes()
    assert text != (tmp_path / "c" / "trajectory.csv").read_bytes()
    assert a.success and b.success and c.success


def test_sixteen_followers_fly_without_touching():
    sc = open_scenario(num_followers=16)
    result = fly(sc, np.array([sc.start_m, sc.goal_m]), table(), QUIET)
    assert result.success and result.metrics["collisions"] == 0
    assert result.log.pos_m.shape[1] == 17


def test_campaign_from_index_writes_summary_and_report(tmp_path):
    save_scenario(open_scenario(), tmp_path / "a.yaml")
    save_scenario(cluttered_scenario(), tmp_path / "b.yaml")
    index = tmp_path / "index.yaml"
    index.write_text(
        yaml.safe_dump(
            {"configurations": [{"file": "a.yaml", "type": "E0"}, {"file": "b.yaml", "type": "E1"}]}
        )
    )
    entries = load_campaign_entries(index)
    assert [e.type for e in entries] == ["E0", "E1"]
    assert [e.scenario.name for e in load_campaign_entries([tmp_path / "a.yaml"])] == ["open"]
    out = tmp_path / "campaign"
    summary = run_campaign(
        index,
        2,
        ScenarioAStarPlanner(),
        out,
        seed=3,
        parameters=table(),
        config=CampaignConfig(write_flights="none", flight=QUIET),
        progress=False,
    )
    assert summary["runs"] == 4 and summary["successes"] == 4 and summary["collisions"] == 0
    assert summary["success_rate_by_type"] == {"E0": 1.0, "E1": 1.0}
    assert [r["seed"] for r in summary["per_run"]] == [[3, 0, 0], [3, 0, 1], [3, 1, 0], [3, 1, 1]]
    assert "human" in summary["follower_speed_near_all_m_s"]  # near the human only at the goal
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["runs"] == 4
    report = (out / "report.md").read_text()
    assert "92%" in report and "100%" in report
    assert not (out / "flights").exists()


def test_campaign_rejects_a_bad_index(tmp_path):
    bad = tmp_path / "index.yaml"
    bad.write_text("configurations: []\n")
    with pytest.raises(Exception, match="configurations"):
        load_campaign_entries(bad)


class _ThroughTheWallPlanner:
    """A geometry planner that draws the straight line and says it cannot stand behind it."""

    name = "straight"
    image_size_px = 64

    def plan_scenario(self, scenario):
        from impedance_diffusion.planning.base import Plan

        line = np.array([scenario.start_m, scenario.goal_m], float)
        return Plan(line * 10, line, "straight", 0.0, valid=False, failure_reason="crosses the pole")


def test_campaign_refuses_an_invalid_plan_unless_allowed(tmp_path):
    pole = Obstacle("pole", "cylinder", 1.75, 1.75, radius_m=0.15, height_m=2.0)
    save_scenario(
        Scenario("wall", Arena(3.5, 3.5, 1.0), (pole,), (0.6, 1.75), (2.9, 1.75)), tmp_path / "s.yaml"
    )
    planner = _ThroughTheWallPlanner()
    common = dict(seed=0, parameters=table(), progress=False)
    summary = run_campaign(
        tmp_path / "s.yaml",
        2,
        planner,
        tmp_path / "refused",
        config=CampaignConfig(write_flights="none"),
        **common,
    )
    assert summary["successes"] == 0 and summary["collisions"] == 0
    assert [r["failure_reason"] for r in summary["per_run"]] == ["invalid_plan", "invalid_plan"]
    flown = run_campaign(
        tmp_path / "s.yaml",
        1,
        planner,
        tmp_path / "flown",
        config=CampaignConfig(write_flights="none", allow_invalid=True),
        **common,
    )
    assert flown["per_run"][0]["failure_reason"] != "invalid_plan"  # flown: the flight's own verdict
