"""Benchmark of the execution layer: swarm-controller step time and simulator real-time factor.

Usage: python scripts/bench_control.py [--followers 8] [--steps 2000] [--scenario scenarios/paper/e6_a.yaml]

Reports, on this machine:
* the median / 95th percentile wall time of one ``SwarmController.step`` for 1 leader + F followers;
* the real-time factor of the simulator alone (physics at 240 Hz, contact checks) for the default swarm;
* the real-time factor of whole closed-loop flights (controller + safety + simulator + logging).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from impedance_diffusion.control.controller import ControllerConfig, SwarmController
from impedance_diffusion.flight.loop import FlightConfig, fly, initial_positions_m
from impedance_diffusion.planning.scenario_planning import ScenarioAStarPlanner, plan_on_scenario
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.retrieval.parameters import ParameterTable
from impedance_diffusion.sim.simulator import SimulatedBackend
from impedance_diffusion.world.obstacle_field import ObstacleField
from impedance_diffusion.world.scenario import Scenario, SwarmSettings
from impedance_diffusion.world.scenario_io import load_scenario


def bench_controller(
    scenario: Scenario, followers: int, steps: int, table: ParameterTable
) -> dict[str, float]:
    """Time controller steps on a simulated flight of ``followers`` followers (the sim is not timed)."""
    field = ObstacleField(scenario.obstacles)
    angles = SwarmSettings(num_followers=followers).angles_rad()
    path = np.array([scenario.start_m, scenario.goal_m], float)
    cfg = ControllerConfig()
    ctl = SwarmController(field, path, table, angles, scenario.arena.altitude_m, cfg)
    sim = SimulatedBackend(scenario, followers + 1)
    start = np.asarray(scenario.start_m, float)
    swarm = dataclasses.replace(scenario, swarm=SwarmSettings(num_followers=followers))
    sim.reset(initial_positions_m(swarm, start, ctl.initial_separation_m(start)))
    r = sim.read_poses()
    ctl.reset(r)
    times = []
    for _ in range(steps):
        r = sim.read_poses()
        centres = sim.read_obstacle_positions()
        t0 = time.perf_counter()
        out = ctl.step(r, centres)
        times.append(time.perf_counter() - t0)
        sim.send_setpoints(out.setpoints_m)
        sim.advance(cfg.dt_s)
        if out.goal_reached:
            ctl.reset(r)
    t = np.array(times) * 1e3
    return {
        "followers": followers,
        "steps": steps,
        "median_ms": float(np.median(t)),
        "p95_ms": float(np.percentile(t, 95)),
        "mean_ms": float(t.mean()),
    }


def bench_simulator(scenario: Scenario, drones: int, seconds: float) -> dict[str, float]:
    """Real-time factor of the simulator alone, stepping at 24 Hz with fixed setpoints."""
    sim = SimulatedBackend(scenario, drones)
    start = np.array([*scenario.start_m, scenario.arena.altitude_m])
    sim.reset(np.tile(start, (drones, 1)) + np.arange(drones)[:, None] * [0.2, 0.0, 0.0])
    goal = np.array([*scenario.goal_m, scenario.arena.altitude_m])
    sim.send_setpoints(np.tile(goal, (drones, 1)))
    steps = int(seconds * 24)
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.read_poses()
        sim.send_setpoints(np.tile(goal, (drones, 1)))
        sim.advance(1 / 24)
    wall = time.perf_counter() - t0
    return {"drones": drones, "sim_s": seconds, "wall_s": wall, "real_time_factor": seconds / wall}


def bench_flights(paths: list[Path], table: ParameterTable) -> dict[str, float]:
    """Closed-loop real-time factor over whole flights (A* plans, not timed; no output files)."""
    sim_s, wall_s = 0.0, 0.0
    cfg = FlightConfig(write_plots=False, write_animation=False, max_time_s=30.0)
    planner = ScenarioAStarPlanner()
    for p in paths:
        sc = load_scenario(p)
        plan = plan_on_scenario(planner, sc).path_m
        t0 = time.perf_counter()
        result = fly(sc, plan, table, cfg)
        wall_s += time.perf_counter() - t0
        sim_s += float(result.log.t_s[-1])
    return {"flights": len(paths), "sim_s": sim_s, "wall_s": wall_s, "real_time_factor": sim_s / wall_s}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--followers", type=int, default=8)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--scenario", type=Path, default=Path("scenarios/paper/e6_a.yaml"))
    parser.add_argument("--index", type=Path, default=Path("scenarios/paper"))
    args = parser.parse_args(argv)
    table = default_parameter_table()
    scenario = load_scenario(args.scenario)
    results = {
        "controller_1_plus_2": bench_controller(scenario, 2, args.steps, table),
        f"controller_1_plus_{args.followers}": bench_controller(scenario, args.followers, args.steps, table),
        "simulator_3_drones": bench_simulator(scenario, 3, 120.0),
        "simulator_17_drones": bench_simulator(scenario, 17, 60.0),
        "closed_loop_flights": bench_flights(sorted(args.index.glob("e*.yaml")), table),
    }
    json.dump(results, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
