"""Benchmark of flights among walking people: the paper's dynamic scenes at several walking speeds.

Usage: python scripts/bench_people.py [--speeds 0.35 0.7 1.0 1.4] [--runs 5] [--planners astar diffusion]
[--out runs/bench_people.json]

Every dynamic configuration of ``scenarios/paper/index.yaml`` (E7, E8 and their variants) is flown with every
person's walking speed set to each value, ``--runs`` seeded runs each (campaign settings: 0.5 mm pose noise,
3 cm start jitter, ``default_rng([seed, scenario, run])``), on the plan of each planner (planned once per
scenario on its time-0 image, which does not depend on the walking speed). Reports success and contacts per
(planner, speed) (``successes``: the flight's own verdict; ``leader_reached``: the leader reached the goal, whatever
the followers did), and the follower and leader speeds near people.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from impedance_diffusion.evaluation.campaign import CampaignConfig, load_campaign_entries
from impedance_diffusion.evaluation.crossing_bound import (
    space_time_person_gap_m,
    straight_crossing_separation_m,
)
from impedance_diffusion.flight.loop import fly
from impedance_diffusion.planning.scenario_planning import make_planner, plan_on_scenario
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.world.obstacle_field import ObstacleField
from impedance_diffusion.world.scenario import Scenario


def with_walking_speed(scenario: Scenario, speed_m_s: float) -> Scenario:
    """``scenario`` with every moving obstacle walking at ``speed_m_s`` (every leg, pauses kept)."""
    obstacles = []
    for o in scenario.obstacles:
        if o.motion is not None:
            changes: dict[str, object] = {"speed_m_s": speed_m_s}
            legs = getattr(o.motion, "leg_speeds_m_s", None)
            if legs is not None:
                changes["leg_speeds_m_s"] = (speed_m_s,) * len(legs)
            o = replace(o, motion=replace(o.motion, **changes))
        obstacles.append(o)
    return replace(scenario, obstacles=tuple(obstacles))


def approach_near_people_m_s(log, field: ObstacleField, radius_m: float = 1.0) -> dict[str, float | None]:
    """Speeds of the drones within ``radius_m`` (surface distance) of a person, over the whole flight.

    Returns the mean speed, the 95th percentile of the speed, and the 95th percentile and maximum of the
    approach speed (the velocity component towards the person, ``-v . n``), or None where no drone came
    that close.
    """
    cols = [i for i, k in enumerate(field.kinds) if k == "human"]
    empty = {"speed_mean": None, "speed_p95": None, "approach_p95": None, "approach_max": None}
    if not cols or log.num_steps == 0:
        return empty
    dist, normal = field.query_batched(log.pos_m[..., :2], log.obstacle_xy_m)
    dist, normal = dist[..., cols], normal[..., cols, :]
    v = log.vel_m_s[..., None, :2]
    approach = -(v * normal).sum(axis=-1)  # (T, N, P)
    near = dist < radius_m
    if not near.any():
        return empty
    speed = np.broadcast_to(np.hypot(v[..., 0], v[..., 1]), near.shape)[near]
    return {
        "speed_mean": float(speed.mean()),
        "speed_p95": float(np.percentile(speed, 95)),
        "approach_p95": float(np.percentile(approach[near], 95)),
        "approach_max": float(approach[near].max()),
    }


def _parse_value(text: str) -> bool | float | str:
    """``true``/``false`` as a bool, a number as a float, anything else as the text."""
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    try:
        return float(text)
    except ValueError:
        return text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--index", default="scenarios/paper/index.yaml")
    parser.add_argument("--speeds", type=float, nargs="+", default=[0.35, 0.7, 1.0, 1.4])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--planners", nargs="+", default=["astar", "diffusion"])
    parser.add_argument("--scenarios", nargs="*", default=None, help="only these configurations (e.g. E7_B)")
    parser.add_argument("--out", default=None, help="write the per-run records and summary as JSON")
    parser.add_argument(
        "--feasibility",
        action="store_true",
        help="only print the bounds per scene and speed: the straight crossing's (straight_crossing_separation_m, "
        "centre to footprint) and any trip's (space_time_person_gap_m, body gap)",
    )
    parser.add_argument(
        "--people",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="PeopleConfig overrides, e.g. enabled=false or gap_acceptance.enabled=false",
    )
    parser.add_argument(
        "--apf",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="APFConfig (leader) overrides, e.g. feedforward_lag=false cruise_speed_m_s=none",
    )
    parser.add_argument(
        "--slots",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="SlotAssignmentConfig overrides, e.g. enabled=false",
    )
    args = parser.parse_args(argv)
    entries = [e for e in load_campaign_entries(args.index) if e.scenario.is_dynamic]
    seed_index = {
        e.scenario.name: i for i, e in enumerate(entries)
    }  # a configuration's seeds, filtered or not
    if args.scenarios:
        entries = [e for e in entries if e.scenario.name in args.scenarios]
    if args.feasibility:
        for e in entries:
            for speed in args.speeds:
                sc = with_walking_speed(e.scenario, speed)
                row = {"scenario": e.scenario.name, "speed_m_s": speed}
                for near in (1.0, 1.5):
                    for limit in (0.6, None):
                        key = f"near_{near}_approach_{limit}"
                        row[key] = round(straight_crossing_separation_m(sc, near, limit), 3)
                row["any_trip_body_gap"] = round(space_time_person_gap_m(sc), 3)
                print(json.dumps(row))
        return 0
    table = default_parameter_table()
    campaign = CampaignConfig()
    people = campaign.flight.controller.people
    for item in args.people:
        key, _, text = item.partition("=")
        value = _parse_value(text)
        if "." in key:  # a nested config, e.g. lane_slots.enabled=false
            outer, inner = key.split(".", 1)
            people = replace(people, **{outer: replace(getattr(people, outer), **{inner: value})})
        else:
            people = replace(people, **{key: value})
    apf = campaign.flight.controller.apf
    for item in args.apf:
        key, _, text = item.partition("=")
        value = None if text.lower() == "none" else _parse_value(text)
        apf = replace(apf, **{key: value})
    slots = campaign.flight.controller.slot_assignment
    for item in args.slots:
        key, _, text = item.partition("=")
        slots = replace(slots, **{key: _parse_value(text)})
    cfg = replace(
        campaign.flight,
        controller=replace(campaign.flight.controller, people=people, apf=apf, slot_assignment=slots),
        start_jitter_m=campaign.start_jitter_m,
        simulator=replace(campaign.flight.simulator, pose_noise_m=campaign.pose_noise_m),
        write_plots=False,
        write_animation=False,
    )
    records, summary = [], []
    for planner_name in args.planners:
        planner = make_planner(planner_name)
        plans = {}
        for e in entries:
            t0 = time.perf_counter()
            plans[e.scenario.name] = plan_on_scenario(planner, e.scenario).path_m
            print(f"{planner_name} plan {e.scenario.name}: {time.perf_counter() - t0:.2f} s", file=sys.stderr)
        for speed in args.speeds:
            rows = []
            for e in entries:
                i = seed_index[e.scenario.name]
                scenario = with_walking_speed(e.scenario, speed)
                for k in range(args.runs):
                    rng = np.random.default_rng([args.seed, i, k])
                    result = fly(scenario, plans[e.scenario.name], table, cfg, rng=rng)
                    m = result.metrics
                    near = approach_near_people_m_s(result.log, ObstacleField(scenario.obstacles))
                    rows.append(
                        {
                            "planner": planner_name,
                            "speed_m_s": speed,
                            "scenario": e.scenario.name,
                            "run": k,
                            "success": m["success"],
                            "leader_reached": m.get("leader_time_to_goal_s", m["time_to_goal_s"]) is not None,
                            "failure_reason": m["failure_reason"],
                            "collisions": m["collisions"],
                            "contact_classes": [c["obstacle_class"] for c in m["collision_events"]],
                            "time_to_goal_s": m["time_to_goal_s"],
                            "follower_speed_near_human_m_s": m["follower_speed_near_m_s"].get("human"),
                            "leader_speed_near_human_m_s": m["leader_speed_near_m_s"].get("human"),
                            "min_clearance_human_m": m["min_clearance_m"].get("human"),
                            **{f"near_people_{k}_m_s": v for k, v in near.items()},
                        }
                    )
            records += rows

            def mean(key: str, rows: list[dict] = rows) -> float | None:
                vals = [r[key] for r in rows if r[key] is not None]
                return float(np.mean(vals)) if vals else None

            row = {
                "planner": planner_name,
                "speed_m_s": speed,
                "runs": len(rows),
                "successes": sum(r["success"] for r in rows),
                "leader_reached": sum(r["leader_reached"] for r in rows),
                "runs_with_contact": sum(r["collisions"] > 0 for r in rows),
                "successes_per_scenario": {
                    name: sum(r["success"] for r in rows if r["scenario"] == name)
                    for name in dict.fromkeys(r["scenario"] for r in rows)
                },
                "failures": sorted(
                    {f"{r['scenario']}:{r['failure_reason']}" for r in rows if not r["success"]}
                ),
                "time_to_goal_s": mean("time_to_goal_s"),
                "follower_speed_near_human_m_s": mean("follower_speed_near_human_m_s"),
                "leader_speed_near_human_m_s": mean("leader_speed_near_human_m_s"),
                "near_people_speed_mean_m_s": mean("near_people_speed_mean_m_s"),
                "near_people_speed_p95_m_s": mean("near_people_speed_p95_m_s"),
                "near_people_approach_p95_m_s": mean("near_people_approach_p95_m_s"),
                "near_people_approach_max_m_s": max(
                    (
                        r["near_people_approach_max_m_s"]
                        for r in rows
                        if r["near_people_approach_max_m_s"] is not None
                    ),
                    default=None,
                ),
                "min_clearance_human_m": min(
                    (r["min_clearance_human_m"] for r in rows if r["min_clearance_human_m"] is not None),
                    default=None,
                ),
            }
            summary.append(row)
            print(json.dumps(row))
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps({"summary": summary, "records": records}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
