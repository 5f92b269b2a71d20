"""The paper campaign flown on crazyflow beside the embedded simulator (docs/benchmarks.md, "crazyflow").

Every configuration of ``scenarios/paper/index.yaml`` is planned once with the A* baseline and flown ``--runs``
times on each backend with the campaign's settings (3 cm start jitter, 0.5 mm pose noise, Table I parameters,
40 s limit), run ``k`` of configuration ``i`` seeded ``default_rng([seed, i, k])`` on both. Prints one JSON
summary per backend: runs, successes, collisions, failure reasons, mean time to goal, and the simulation speed
(simulated flight time / wall time of the flights, x real time).

Run with the ``[crazyflow]`` extra: ``SCIPY_ARRAY_API=1 OMP_NUM_THREADS=1 python
scripts/bench_crazyflow_campaign.py --runs 5 --out runs/bench_crazyflow.json`` (``--shape-setpoints``: with
setpoint shaping on).
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np

from impedance_diffusion.atomic_io import write_text_atomic
from impedance_diffusion.backends.crazyflow_backend import CrazyflowBackend, CrazyflowConfig
from impedance_diffusion.evaluation.campaign import CampaignConfig, load_campaign_entries
from impedance_diffusion.flight.loop import fly
from impedance_diffusion.planning.scenario_planning import ScenarioAStarPlanner, plan_on_scenario
from impedance_diffusion.retrieval.database import default_parameter_table

REPO = Path(__file__).resolve().parents[1]


def _summary(records: list[dict], wall_s: float) -> dict[str, object]:
    times = [r["time_to_goal_s"] for r in records if r["success"]]
    flown = sum(r["flight_s"] for r in records)
    return {
        "runs": len(records),
        "successes": sum(r["success"] for r in records),
        "runs_with_collision": sum(r["collisions"] > 0 for r in records),
        "collisions": sum(r["collisions"] for r in records),
        "failure_reasons": dict(Counter(r["failure_reason"] for r in records if not r["success"])),
        "time_to_goal_s_mean": float(np.mean(times)) if times else None,
        "flight_time_s": flown,
        "wall_s": wall_s,
        "x_real_time": flown / wall_s if wall_s > 0 else None,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--index", default=str(REPO / "scenarios" / "paper" / "index.yaml"))
    parser.add_argument("--backends", default="sim,crazyflow")
    parser.add_argument("--out", default=None, help="write the summaries and per-run records here (JSON)")
    parser.add_argument("--shape-setpoints", action="store_true", help="fly with setpoint shaping on")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    campaign = CampaignConfig()
    flight = replace(
        campaign.flight,
        start_jitter_m=campaign.start_jitter_m,
        simulator=replace(campaign.flight.simulator, pose_noise_m=campaign.pose_noise_m),
        write_plots=False,
        write_animation=False,
    )
    if args.shape_setpoints:
        flight = flight.with_shaped_setpoints()
    parameters = default_parameter_table()
    entries = load_campaign_entries(args.index)
    paths = [plan_on_scenario(ScenarioAStarPlanner(), e.scenario).path_m for e in entries]
    result: dict[str, object] = {}
    for name in args.backends.split(","):
        records, wall = [], 0.0
        for i, (entry, path) in enumerate(zip(entries, paths, strict=True)):
            for k in range(args.runs):
                rng = np.random.default_rng([args.seed, i, k])
                backend = None
                if name == "crazyflow":
                    noise = CrazyflowConfig(pose_noise_m=campaign.pose_noise_m)
                    noise_rng = np.random.default_rng([args.seed, i, k, 1])
                    backend = CrazyflowBackend(entry.scenario, config=noise, rng=noise_rng)
                t0 = time.perf_counter()
                out = fly(entry.scenario, path, parameters, flight, None, rng, backend)
                dt = time.perf_counter() - t0
                wall += dt
                m = out.metrics
                records.append(
                    {
                        "scenario": entry.scenario.name,
                        "type": entry.type,
                        "run": k,
                        "success": bool(out.success),
                        "failure_reason": m.get("failure_reason"),
                        "collisions": int(m.get("collisions", 0)),
                        "time_to_goal_s": m.get("time_to_goal_s"),
                        "flight_s": float(out.log.t_s[-1]) if len(out.log.t_s) else 0.0,
                        "wall_s": dt,
                    }
                )
                print(f"{name} {entry.scenario.name} run{k}: {records[-1]}", flush=True)
        result[name] = {"summary": _summary(records, wall), "records": records}
        print(json.dumps({name: result[name]["summary"]}, indent=2), flush=True)
    if args.out:
        write_text_atomic(args.out, json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
