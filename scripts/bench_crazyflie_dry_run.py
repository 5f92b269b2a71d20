"""Benchmark of the Crazyflie backend's control loop: timing of the 24 Hz setpoint stream in a real-time dry run.

Usage: python scripts/bench_crazyflie_dry_run.py [--flights 3] [--scenario scenarios/paper/e1_a.yaml]

Flies the scenario (A* path, Table I parameters) with ``CrazyflieBackend(dry_run=True)`` on the real clock,
as ``impdiff fly --backend crazyflie --dry-run`` does, and reports from ``setpoints.csv`` the intervals
between consecutive setpoint batches and each batch's lateness against the ideal 1/24 s grid
(p50 / p99 / max, in ms), and the number of overrun steps.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np
import yaml

from impedance_diffusion.backends.crazyflie import CrazyflieBackend, parse_swarm_file
from impedance_diffusion.backends.crazyflie.setpoint_log import read_setpoints_csv
from impedance_diffusion.flight.loop import FlightConfig, fly
from impedance_diffusion.planning.scenario_planning import ScenarioAStarPlanner, plan_on_scenario
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.world.scenario_io import load_scenario

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "src/impedance_diffusion/data_files/swarm_example.yaml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--flights", type=int, default=3)
    parser.add_argument("--scenario", default=str(REPO / "scenarios/paper/e1_a.yaml"))
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    data = yaml.safe_load(EXAMPLE.read_text())
    data.update(takeoff_duration_s=0.5, land_duration_s=0.5)  # the stream's timing does not depend on them
    swarm = parse_swarm_file(data, str(EXAMPLE))
    path = plan_on_scenario(ScenarioAStarPlanner(), scenario).path_m
    config = FlightConfig(write_plots=False, write_animation=False)
    dt = config.controller.dt_s
    intervals, lateness, overruns, steps = [], [], 0, 0
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.flights):
            csv = Path(tmp) / f"setpoints{k}.csv"
            backend = CrazyflieBackend(swarm, dry_run=True, setpoints_csv=csv)
            fly(scenario, path, default_parameter_table(), config, backend=backend)
            t = read_setpoints_csv(csv)[:: swarm.num_drones, 0]
            intervals.append(np.diff(t))
            lateness.append(t - (t[0] + dt * np.arange(t.size)))
            overruns += backend.overruns
            steps += t.size

    def stats(x: np.ndarray) -> dict[str, float]:
        return {
            q: round(float(v) * 1e3, 3)
            for q, v in zip(("p50", "p99", "max"), np.percentile(x, [50, 99, 100]), strict=True)
        }

    gaps = np.concatenate(intervals)
    report = {
        "control_rate_hz": round(1 / dt, 3),
        "steps": steps,
        "interval_ms": stats(gaps),
        "interval_error_ms": stats(np.abs(gaps - dt)),
        "lateness_ms": stats(np.concatenate(lateness)),
        "overruns": overruns,
    }
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
