"""`impdiff fly`, `impdiff campaign`, `impdiff demo` and `impdiff eval planner` end to end (A* plans, fast)."""

from __future__ import annotations

import csv
import json

from impedance_diffusion.cli.main import main

from ..conftest import PAPER_SCENARIOS


def test_fly_writes_trajectory_metrics_and_plots(tmp_path, capsys):
    out = tmp_path / "fly"
    code = main(
        [
            "fly",
            str(PAPER_SCENARIOS / "e8_a.yaml"),
            "--planner",
            "astar",
            "--semantics",
            "table",
            "--out",
            str(out),
            "--seed",
            "3",
            "--followers",
            "3",
            "--no-animation",
        ]
    )
    assert code == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["success"] and metrics["collisions"] == 0 and metrics["failure_reason"] is None
    for key in (
        "time_to_goal_s",
        "min_clearance_m",
        "min_inter_drone_m",
        "follower_speed_near_m_s",
        "formation_error_rms_m",
        "max_deflection_m",
    ):
        assert key in metrics
    assert "human" in metrics["follower_speed_near_m_s"]
    with (out / "trajectory.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    # 1 leader + 3 followers at 24 Hz, obstacles logged beside them
    assert any(k.startswith("drone3_") for k in rows[0]) and not any(k.startswith("drone4_") for k in rows[0])
    assert abs(float(rows[1]["t_s"]) - float(rows[0]["t_s"]) - 1 / 24) < 1e-4  # written with 5 decimals
    assert (out / "top_view.png").is_file() and (out / "time_series.png").is_file()
    assert json.loads((out / "mission.json").read_text())["success"]


def test_campaign_summary(tmp_path):
    out = tmp_path / "campaign"
    assert (
        main(
            [
                "campaign",
                "--scenarios",
                str(PAPER_SCENARIOS / "e1_a.yaml"),
                "--runs",
                "2",
                "--planner",
                "astar",
                "--out",
                str(out),
                "--write-flights",
                "none",
            ]
        )
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"] == 2 and summary["successes"] == 2 and summary["collisions"] == 0
    assert "92%" in (out / "report.md").read_text()


def test_campaign_shape_setpoints_keeps_every_runs_setpoint_steps_within_the_bound(tmp_path):
    """`impdiff campaign --shape-setpoints`: each run's largest setpoint step per drone within v_max dt +
    a_max dt^2 / 2; without the option a follower's setpoint jumps past it."""
    from impedance_diffusion.control.controller import ControllerConfig

    control = ControllerConfig()
    bound = control.shaping.max_step_m(control.dt_s)
    steps = {}
    for name, extra in (("shaped", ["--shape-setpoints"]), ("unshaped", [])):
        out = tmp_path / name
        args = ["campaign", "--scenarios", str(PAPER_SCENARIOS / "e1_a.yaml"), "--runs", "2"]
        args += ["--planner", "astar", "--out", str(out), "--write-flights", "none", *extra]
        assert main(args) == 0
        runs = json.loads((out / "summary.json").read_text())["per_run"]
        assert len(runs) == 2
        steps[name] = max(max(r["max_setpoint_step_m"]) for r in runs)
    assert steps["shaped"] <= bound + 1e-6
    assert steps["unshaped"] > 2 * bound


def test_eval_planner_astar_on_paper_scenarios(tmp_path, capsys):
    out = tmp_path / "eval.json"
    assert (
        main(
            ["eval", "planner", "--planner", "astar", "--scenarios", str(PAPER_SCENARIOS), "--out", str(out)]
        )
        == 0
    )
    result = json.loads(out.read_text())
    agg = result["aggregate"]
    assert agg["generation_rate"] == 1.0 and agg["collision_ratio"] == 0.0 and agg["goal_error_m"] < 1e-9
    assert agg["length_ratio_astar"] == 1.0
    assert len(result["per_sample"]) == 20 and "| E8 | 2 Human |" in result["table_iii"]


def test_eval_planner_needs_one_source(tmp_path, capsys):
    assert main(["eval", "planner", "--planner", "astar", "--out", str(tmp_path / "x.json")]) == 2
    assert "exactly one of" in capsys.readouterr().err


def test_fly_plan_among_people_keeps_the_swarm_farther_from_the_walkers(tmp_path):
    """`impdiff fly` flies the leader on the space-time plan by default: E8's two walkers are passed farther
    away, and sooner, than by the yields alone (`--no-plan-among-people`)."""
    outcome = {}
    for name, extra in (("plan", []), ("yields", ["--no-plan-among-people"])):
        out = tmp_path / name
        args = ["fly", str(PAPER_SCENARIOS / "e8_b.yaml"), "--planner", "astar", "--out", str(out)]
        assert main([*args, "--no-animation", *extra]) == 0
        outcome[name] = json.loads((out / "metrics.json").read_text())
    plan, yields = outcome["plan"], outcome["yields"]
    assert plan["success"] and plan["collisions"] == 0
    assert plan["min_clearance_m"]["human"] >= yields["min_clearance_m"]["human"] + 0.05
    assert plan["flight_time_s"] < yields["flight_time_s"]
