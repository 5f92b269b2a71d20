"""CLI handlers of `impdiff fly` and `impdiff campaign`."""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from impedance_diffusion.errors import ConfigError


def register(sub: argparse._SubParsersAction) -> None:
    fly = sub.add_parser("fly", help="perceive, plan and fly a scenario in the simulator")
    fly.add_argument("scenario", help="scenario YAML")
    fly.add_argument("--planner", choices=("astar", "diffusion"), default="diffusion")
    fly.add_argument(
        "--semantics",
        choices=("perceive", "table"),
        default="perceive",
        help="perceive: image -> reader -> retrieval; table: the true classes' Table I rows",
    )
    fly.add_argument("--reader", default="default", help="scene reader for --semantics perceive")
    fly.add_argument("--out", required=True)
    fly.add_argument("--seed", type=int, default=0)
    fly.add_argument("--followers", type=int, default=None, help="override the scenario's follower count")
    fly.add_argument("--max-time-s", type=float, default=60.0)
    fly.add_argument("--no-animation", action="store_true")
    fly.set_defaults(handler=cmd_fly)

    campaign = sub.add_parser("campaign", help="fly every configuration of a scenario index several times")
    campaign.add_argument(
        "--scenarios", required=True, help="folder with index.yaml, or an index / scenario file"
    )
    campaign.add_argument("--runs", type=int, default=5)
    campaign.add_argument("--planner", choices=("astar", "diffusion"), default="astar")
    campaign.add_argument("--out", required=True)
    campaign.add_argument("--seed", type=int, default=0)
    campaign.add_argument("--write-flights", choices=("first", "none", "all"), default="first")
    campaign.set_defaults(handler=cmd_campaign)


def _with_followers(scenario, followers: int | None):
    if followers is None:
        return scenario
    if not 0 <= followers <= 64:
        raise ConfigError(f"--followers = {followers}: must be in [0, 64]")
    from impedance_diffusion.world.scenario import SwarmSettings

    return replace(scenario, swarm=SwarmSettings(num_followers=followers))


def cmd_fly(args: argparse.Namespace) -> int:
    from impedance_diffusion.flight.loop import FlightConfig
    from impedance_diffusion.pipeline import MissionConfig, run_mission
    from impedance_diffusion.world.scenario_io import load_scenario

    scenario = _with_followers(load_scenario(args.scenario), args.followers)
    flight = FlightConfig(max_time_s=args.max_time_s, write_animation=not args.no_animation)
    config = MissionConfig(planner=args.planner, semantics=args.semantics, reader=args.reader, flight=flight)
    result = run_mission(scenario, config, args.out, np.random.default_rng(args.seed))
    metrics = result.flight.metrics
    print(
        json.dumps(
            {
                k: metrics[k]
                for k in ("success", "failure_reason", "time_to_goal_s", "collisions")
                if k in metrics
            },
            indent=2,
        )
    )
    print(f"wrote {Path(args.out)}/trajectory.csv, metrics.json, mission.json and plots")
    return 0 if result.flight.success else 1


def cmd_campaign(args: argparse.Namespace) -> int:
    from impedance_diffusion.evaluation.campaign import CampaignConfig, run_campaign
    from impedance_diffusion.pipeline import make_planner_fn

    source = Path(args.scenarios)
    if source.is_dir():
        source = source / "index.yaml"
    summary = run_campaign(
        source,
        args.runs,
        make_planner_fn(args.planner),
        args.out,
        seed=args.seed,
        config=CampaignConfig(write_flights=args.write_flights),
    )
    print(
        json.dumps(
            {k: summary[k] for k in ("runs", "successes", "success_rate", "collisions") if k in summary},
            indent=2,
        )
    )
    print(f"wrote {Path(args.out)}/summary.json and report.md")
    return 0
