"""How close the global plans pass to people: the paper's scenes with a person, per planner.

Usage: python scripts/bench_person_margin.py [--planners astar diffusion] [--index scenarios/paper/index.yaml]
       [--estimate margin|margin-unrepaired|no-margin]

Every configuration of the index with a person (a soft obstacle) is planned by each planner (the people where
they stand at time 0); prints per plan whether it is valid, which planner made it (a diffusion plan can fall
back to A*), the candidates tried, the planning time, its length and its smallest surface distance from the
drone's centre to a person and to any other obstacle. ``--estimate`` sets the diffusion planner's occupancy
estimate: ``margin`` (the default, :func:`~impedance_diffusion.planning.scenario_planning.plan_on_scenario`:
people inflated by their Table I separation, the model's route judged without it and repaired onto it),
``margin-unrepaired`` (the margin estimate alone) or ``no-margin`` (people inflated like any obstacle).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from impedance_diffusion.evaluation.campaign import load_campaign_entries
from impedance_diffusion.planning.scenario_planning import (
    make_planner,
    plan_on_scenario,
    planner_view,
    snap_ends,
    start_goal_px,
)
from impedance_diffusion.planning.validity import occupancy_estimate, plan_with_occupancy
from impedance_diffusion.world.geometry import union_signed_distance_m
from impedance_diffusion.world.polyline import polyline_length, resample_by_spacing

ESTIMATES = ("margin", "margin-unrepaired", "no-margin")


def closest_m(path_m: np.ndarray, obstacles) -> float:
    """Smallest distance (m) from the path's centre line, sampled every 5 mm, to the obstacles' footprints."""
    primitives = tuple(p for o in obstacles for p in o.footprint(0.0))
    return float(np.min(union_signed_distance_m(primitives, resample_by_spacing(path_m, 0.005))))


def plan_with_estimate(planner, scenario, estimate: str):
    """The plan of ``scenario`` with the diffusion planner's occupancy estimate chosen by ``estimate``."""
    if estimate == "margin" or not getattr(planner, "accepts_occupancy", False):
        return plan_on_scenario(planner, scenario)
    image, camera = planner_view(planner, scenario)
    start_px, goal_px = start_goal_px(scenario, camera)
    margin_m = None if estimate == "margin-unrepaired" else 0.0
    occupancy = occupancy_estimate(scenario, camera, person_margin_m=margin_m)
    plan = plan_with_occupancy(planner, image, tuple(start_px), tuple(goal_px), occupancy)
    return snap_ends(replace(plan, path_m=camera.pixels_to_metres(plan.path_px)), scenario)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--planners", nargs="+", default=["astar", "diffusion"])
    parser.add_argument("--index", default="scenarios/paper/index.yaml")
    parser.add_argument("--estimate", choices=ESTIMATES, default="margin")
    args = parser.parse_args()
    entries = [e for e in load_campaign_entries(args.index) if any(o.is_soft for o in e.scenario.obstacles)]
    print(f"estimate: {args.estimate}")
    print(
        "| planner | scene | valid | made by | candidates | time (s) | length (m) | closest person (m) "
        "| closest other (m) |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for name in args.planners:
        planner = make_planner(name)
        people_m = []
        for entry in entries:
            scenario = entry.scenario
            t0 = time.perf_counter()
            plan = plan_with_estimate(planner, scenario, args.estimate)
            elapsed_s = time.perf_counter() - t0
            people = [o for o in scenario.obstacles if o.is_soft]
            others = [o for o in scenario.obstacles if not o.is_soft]
            person = closest_m(plan.path_m, people)
            other = closest_m(plan.path_m, others) if others else float("inf")
            people_m.append(person)
            print(
                f"| {name} | {scenario.name} | {plan.valid} | {plan.planner} | "
                f"{plan.info.get('num_candidates_tried', '-')} | {elapsed_s:.1f} | "
                f"{polyline_length(plan.path_m):.2f} | {person:.3f} | {other:.3f} |",
                flush=True,
            )
        print(f"| {name} | smallest | | | | | | {min(people_m):.3f} | |")


if __name__ == "__main__":
    main()
