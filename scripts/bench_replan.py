"""Benchmark of re-planning around a person who walks onto the way and stays there.

Usage: python scripts/bench_replan.py [--scenes 20] [--seed 0] [--out runs/bench_replan.json]

Generated scenes (never the paper's): an arena of 3.5-5 m, start and goal 0.6 m from opposite walls at random
heights, one to three poles away from the straight way, and a person who starts at a side wall, walks at
0.4-1.2 m/s to a point 35-65 % along the straight way and stands there for the rest of the flight. The global
plan is made at t = 0 (A* policy: the person is not in the way yet). Each scene is flown three ways with the
same seed (campaign settings: 0.5 mm pose noise, 3 cm start jitter): without re-planning, re-planning with the
A* policy on the snapshot (what missions do), and re-planning with the shipped diffusion planner on the
snapshot's rendered top view (only a valid plan is taken). Reports success (the whole swarm in place),
contacts, time to goal, re-plans and the planner's time per re-plan.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from impedance_diffusion.errors import InputError
from impedance_diffusion.evaluation.campaign import CampaignConfig
from impedance_diffusion.flight.loop import FlightConfig, fly
from impedance_diffusion.planning.scenario_planning import (
    ScenarioAStarPlanner,
    make_planner,
    plan_on_scenario,
    replan_on_snapshot,
)
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.world.scenario import Arena, Motion, Obstacle, Scenario, SwarmSettings


def blocked_scene(rng: np.random.Generator, index: int) -> Scenario:
    """One generated scene: a person walks onto the straight way and stops there (see the module docstring)."""
    side = float(rng.uniform(3.5, 5.0))
    start = (0.6, float(rng.uniform(1.2, side - 1.2)))
    goal = (side - 0.6, float(rng.uniform(1.2, side - 1.2)))
    frac = float(rng.uniform(0.35, 0.65))
    stop = (start[0] + frac * (goal[0] - start[0]), start[1] + frac * (goal[1] - start[1]))
    from_top = bool(rng.integers(2))
    person = Obstacle(
        "person",
        "human",
        stop[0],
        side - 0.35 if from_top else 0.35,
        radius_m=0.25,
        height_m=1.75,
        motion=Motion((stop,), float(rng.uniform(0.4, 1.2)), False),
    )
    obstacles = [person]
    direction = np.subtract(goal, start) / np.linalg.norm(np.subtract(goal, start))
    normal = np.array([-direction[1], direction[0]])
    for k in range(int(rng.integers(1, 4))):
        along = np.add(start, float(rng.uniform(0.25, 0.85)) * np.subtract(goal, start))
        centre = along + normal * float(rng.choice([-1, 1]) * rng.uniform(0.7, 1.2))
        if 0.3 < centre[0] < side - 0.3 and 0.3 < centre[1] < side - 0.3:
            obstacles.append(
                Obstacle(f"pole_{k}", "cylinder", *map(float, centre), radius_m=0.1, height_m=2.0)
            )
    return Scenario(
        f"blocked_{index:02d}", Arena(side, side, 1.0), tuple(obstacles), start, goal, SwarmSettings(2)
    )


def diffusion_replanner():
    """Re-planning with the shipped diffusion planner on the snapshot's top view (a valid plan or an error)."""
    planner = make_planner("diffusion")

    def replan(world: Scenario, start_m: np.ndarray, goal_m: np.ndarray) -> np.ndarray:
        snapshot = replace(world, start_m=tuple(map(float, start_m)), goal_m=tuple(map(float, goal_m)))
        plan = plan_on_scenario(planner, snapshot)
        if not plan.valid:
            raise InputError(f"diffusion re-plan invalid: {plan.failure_reason}")
        return plan.path_m

    return replan


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="runs/bench_replan.json")
    args = parser.parse_args(argv)
    table = default_parameter_table()
    campaign = CampaignConfig()
    cfg = FlightConfig(
        max_time_s=40.0, write_plots=False, write_animation=False, start_jitter_m=campaign.start_jitter_m
    )
    cfg = replace(cfg, simulator=replace(cfg.simulator, pose_noise_m=campaign.pose_noise_m))
    modes = {"none": None, "astar": replan_on_snapshot, "diffusion": diffusion_replanner()}
    rows = []
    for i in range(args.scenes):
        scene = blocked_scene(np.random.default_rng([args.seed, i]), i)
        path = plan_on_scenario(ScenarioAStarPlanner(), scene).path_m
        row = {"scene": scene.name, "arena_m": scene.arena.width_m}
        for mode, replanner in modes.items():
            t0 = time.perf_counter()
            result = fly(
                scene, path, table, cfg, rng=np.random.default_rng([args.seed, i, 1]), replanner=replanner
            )
            events = result.metrics["replan_events"]
            row[mode] = {
                "success": result.success,
                "failure_reason": result.failure_reason,
                "collisions": len(result.collisions),
                "time_to_goal_s": result.time_to_goal_s,
                "replans": len(events),
                "replans_ok": sum(e["ok"] for e in events),
                "plan_ms": [e["plan_ms"] for e in events],
                "wall_s": round(time.perf_counter() - t0, 2),
            }
        rows.append(row)
        print(
            scene.name,
            " ".join(f"{m}={row[m]['failure_reason'] or 'ok'}/{row[m]['replans']}" for m in modes),
            flush=True,
        )
    summary = {}
    for mode in modes:
        runs = [r[mode] for r in rows]
        times = [r["time_to_goal_s"] for r in runs if r["time_to_goal_s"] is not None]
        plan_ms = [ms for r in runs for ms in r["plan_ms"]]
        summary[mode] = {
            "success": sum(r["success"] for r in runs),
            "runs": len(runs),
            "collisions": sum(r["collisions"] for r in runs),
            "replans": sum(r["replans"] for r in runs),
            "replans_ok": sum(r["replans_ok"] for r in runs),
            "time_to_goal_s_mean": float(np.mean(times)) if times else None,
            "plan_ms_median": float(np.median(plan_ms)) if plan_ms else None,
        }
    report = {"date": time.strftime("%Y-%m-%d"), "summary": summary, "scenes": rows}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2))
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
