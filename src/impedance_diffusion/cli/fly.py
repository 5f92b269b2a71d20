"""CLI handlers of `impdiff fly` and `impdiff campaign`."""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

from impedance_diffusion.atomic_io import prepare_output_dir
from impedance_diffusion.cli.common import (
    PLANNERS_WITH_FPV,
    add_diffusion_arguments,
    add_flight_arguments,
    add_json_flag,
    add_people_plan_argument,
    add_planner_argument,
    add_shaping_argument,
    diffusion_settings,
    emit_result,
    flight_config,
    make_cli_planner,
    mission_validity_options,
    seeded_rng,
    with_flight_options,
)
from impedance_diffusion.errors import ConfigError


def register(sub: argparse._SubParsersAction) -> None:
    """Register `fly` and `campaign`."""
    fly = sub.add_parser("fly", help="perceive, plan and fly a scenario in the simulator")
    fly.add_argument("scenario", help="scenario YAML")
    add_planner_argument(fly)
    fly.add_argument(
        "--semantics",
        choices=("perceive", "table"),
        default="perceive",
        help="perceive: image -> reader -> retrieval; table: the true classes' Table I rows",
    )
    fly.add_argument(
        "--reader",
        default=None,
        help="scene reader for --semantics perceive (default: the embedded detector)",
    )
    fly.add_argument("--out", required=True, help="output folder")
    fly.add_argument("--seed", type=int, default=0, help="flight seed (start jitter, sensor noise)")
    fly.add_argument("--followers", type=int, default=None, help="override the scenario's follower count")
    add_flight_arguments(fly)
    fly.add_argument(
        "--backend",
        choices=("sim", "crazyflow", "crazyflie"),
        default="sim",
        help="what flies: the embedded simulator, the crazyflow simulator (the [crazyflow] extra), "
        "or a Crazyflie swarm over cflib (docs/hardware.md)",
    )
    fly.add_argument("--swarm", default=None, help="swarm file (swarm.yaml) of --backend crazyflie")
    fly.add_argument(
        "--dry-run",
        action="store_true",
        help="--backend crazyflie without the radio: ideal drones, the setpoint stream in setpoints.csv",
    )
    add_json_flag(fly)
    add_diffusion_arguments(fly, seed_option="--sampler-seed")
    fly.set_defaults(handler=cmd_fly, out_record="metrics.json")

    campaign = sub.add_parser("campaign", help="fly every configuration of a scenario index several times")
    campaign.add_argument(
        "--scenarios", required=True, help="folder with index.yaml, or an index / scenario file"
    )
    campaign.add_argument("--runs", type=int, default=5, help="runs per configuration")
    add_planner_argument(campaign, PLANNERS_WITH_FPV)
    campaign.add_argument("--out", required=True, help="output folder (summary.json, report.md, flights/)")
    campaign.add_argument("--seed", type=int, default=0, help="base seed")
    campaign.add_argument(
        "--write-flights",
        choices=("first", "none", "all"),
        default="first",
        help="which runs write their trajectory and plots",
    )
    campaign.add_argument(
        "--allow-failures",
        action="store_true",
        help="exit 0 even when runs failed or collided (default: exit 1 then; the summary is written either way)",
    )
    campaign.add_argument(
        "--human-speed",
        default=None,
        metavar="V1,V2,...",
        help="human-speed sweep: fly every scenario with walking humans once per speed (m/s, absolute), every "
        "walking human at that speed; scenarios without one are left out",
    )
    campaign.add_argument(
        "--allow-outside-index",
        action="store_true",
        help="accept index entries outside the index's folder",
    )
    add_shaping_argument(campaign)
    add_people_plan_argument(campaign)
    add_json_flag(campaign)
    add_diffusion_arguments(campaign, seed_option="--sampler-seed")
    campaign.set_defaults(handler=cmd_campaign, out_record="summary.json")


def _with_followers(scenario, followers: int | None):
    if followers is None:
        return scenario
    if not 0 <= followers <= 64:
        raise ConfigError(f"--followers = {followers}: must be in [0, 64]")
    from impedance_diffusion.world.scenario import SwarmSettings

    return replace(scenario, swarm=SwarmSettings(num_followers=followers))


def _flight_backend(args: argparse.Namespace, scenario):
    """None (the simulator), crazyflow's, or the Crazyflie backend of ``--backend crazyflie --swarm FILE``."""
    if args.backend != "crazyflie":
        if args.swarm is not None or args.dry_run:
            raise ConfigError("--swarm and --dry-run need --backend crazyflie")
        if args.backend == "crazyflow":
            from impedance_diffusion.backends.crazyflow_backend import CrazyflowBackend

            return CrazyflowBackend(scenario)
        return None
    if args.swarm is None:
        raise ConfigError("--backend crazyflie needs --swarm swarm.yaml")
    from impedance_diffusion.backends.crazyflie import CrazyflieBackend, load_swarm_file
    from impedance_diffusion.backends.crazyflie.swarm_file import check_swarm_for_mission
    from impedance_diffusion.control.formation import FormationConfig

    swarm = load_swarm_file(args.swarm)
    flown = 1 + scenario.swarm.num_followers
    if swarm.num_drones != flown:
        raise ConfigError(
            f"--swarm {args.swarm}: {swarm.num_drones} drones, the scenario flies {flown}"
            f" (--followers {swarm.num_drones - 1} flies them all)"
        )
    check_swarm_for_mission(swarm, scenario.arena, args.swarm, FormationConfig().min_separation_m)
    return CrazyflieBackend(
        swarm, dry_run=args.dry_run, setpoints_csv=Path(args.out) / "setpoints.csv", arena=scenario.arena
    )


def cmd_fly(args: argparse.Namespace) -> int:
    from impedance_diffusion.pipeline import MissionConfig, run_scenario_mission
    from impedance_diffusion.world.scenario_io import load_scenario

    rng = seeded_rng(args.seed)
    prepare_output_dir(args.out, "--out folder")  # before any model is loaded or flight flown
    flight = flight_config(args)
    scenario = _with_followers(load_scenario(args.scenario), args.followers)
    if args.semantics == "table" and args.reader is not None:
        raise ConfigError("--reader reads the image of --semantics perceive, unused by --semantics table")
    checkpoint, sampler = diffusion_settings(args)
    config = MissionConfig(
        planner=args.planner,
        semantics=args.semantics,
        reader="default" if args.reader is None else args.reader,
        flight=flight,
        checkpoint=checkpoint,
        sampler=sampler,
        **mission_validity_options(args),
    )
    backend = _flight_backend(args, scenario)
    result = run_scenario_mission(scenario, config, out_dir=args.out, rng=rng, backend=backend)
    metrics = result.flight.metrics
    keys = ("success", "failure_reason", "time_to_goal_s", "collisions")
    brief = {k: metrics[k] for k in keys if k in metrics}
    emit_result(
        args,
        {"out_dir": str(args.out), **metrics},
        json.dumps(brief, indent=2)
        + f"\nwrote {Path(args.out)}/trajectory.csv, metrics.json, mission.json and plots",
    )
    return 0 if result.flight.success else 1


def parse_human_speeds(text: str | None) -> tuple[float, ...] | None:
    """``"0.35,0.7"`` -> ``(0.35, 0.7)`` m/s; None stays None; anything else is a one-line ConfigError."""
    if text is None:
        return None
    from impedance_diffusion.evaluation.campaign import MAX_HUMAN_SPEED_M_S

    speeds = []
    for part in text.split(","):
        try:
            value = float(part)
        except ValueError:
            raise ConfigError(f"--human-speed: {part.strip()[:20]!r} is not a number (m/s)") from None
        if not 0.0 < value <= MAX_HUMAN_SPEED_M_S:
            raise ConfigError(f"--human-speed: {value:g} m/s must be > 0 and <= {MAX_HUMAN_SPEED_M_S:g}")
        speeds.append(value)
    return tuple(speeds)


def cmd_campaign(args: argparse.Namespace) -> int:
    from impedance_diffusion.evaluation.campaign import CampaignConfig, run_campaign

    source = Path(args.scenarios)
    if source.is_dir():
        source = source / "index.yaml"
    human_speeds = parse_human_speeds(args.human_speed)
    prepare_output_dir(args.out, "--out folder")  # before the planner is loaded
    flight = CampaignConfig().flight
    summary = run_campaign(
        source,
        args.runs,
        make_cli_planner(args),
        args.out,
        seed=args.seed,
        config=CampaignConfig(
            flight=with_flight_options(args, flight),
            write_flights=args.write_flights,
            human_speeds_m_s=human_speeds,
            allow_invalid=bool(getattr(args, "allow_invalid", False)),
        ),
        allow_outside_index=args.allow_outside_index,
    )
    brief = {k: summary[k] for k in ("runs", "successes", "success_rate", "collisions") if k in summary}
    emit_result(
        args,
        {"out_dir": str(args.out), **summary},
        json.dumps(brief, indent=2) + f"\nwrote {Path(args.out)}/summary.json and report.md",
    )
    clean = summary["successes"] == summary["runs"] and not summary["runs_with_collision"]
    return 0 if clean or args.allow_failures else 1
