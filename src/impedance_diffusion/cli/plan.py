"""CLI handler of `impdiff plan`: a planner on a scenario (as flights plan it), or diffusion on an image."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from impedance_diffusion.atomic_io import prepare_output_dir
from impedance_diffusion.cli.common import (
    add_diffusion_arguments,
    add_json_flag,
    add_planner_argument,
    check_start_goal_px,
    emit_result,
    load_diffusion_planner,
    make_cli_planner,
    parse_camera,
    parse_pixel,
    read_image,
)
from impedance_diffusion.errors import ConfigError, InputError
from impedance_diffusion.planning.metrics import compute_path_metrics
from impedance_diffusion.planning.outputs import write_plan_outputs
from impedance_diffusion.planning.scenario_planning import plan_on_scenario, planner_view, reference_plan
from impedance_diffusion.world.scenario_io import load_scenario


def register(sub: argparse._SubParsersAction) -> None:
    """Register `plan`."""
    plan = sub.add_parser("plan", help="plan a global path (the diffusion planner, or the A* baseline)")
    source = plan.add_mutually_exclusive_group(required=True)
    source.add_argument("--scenario", help="scenario YAML")
    source.add_argument("--image", help="top-view image (diffusion planner only)")
    plan.add_argument("--start", help="start pixel u,v (with --image)")
    plan.add_argument("--goal", help="goal pixel u,v (with --image)")
    plan.add_argument("--camera", help="with --image: 'ortho:WIDTH_M,HEIGHT_M' to also write metres")
    add_planner_argument(plan)
    plan.add_argument("--out", required=True, help="output folder (path.csv, overlay.png, plan.json)")
    add_json_flag(plan)
    add_diffusion_arguments(plan)
    plan.set_defaults(handler=cmd_plan)


def cmd_plan(args: argparse.Namespace) -> int:
    prepare_output_dir(args.out, "--out folder")  # before any model is loaded
    if args.scenario is not None:
        scenario = load_scenario(args.scenario)
        planner = make_cli_planner(args)
        plan = plan_on_scenario(planner, scenario)
        image, _ = planner_view(planner, scenario)
        try:
            reference = reference_plan(scenario).path_m
        except InputError:  # no A* path (a walled-off goal): no length ratio
            reference = None
        metrics = compute_path_metrics(
            plan.path_m, scenario.goal_m, scenario.clearance_fn(), reference
        ).to_dict()
        altitude = scenario.arena.altitude_m
    else:
        if args.planner != "diffusion":
            raise ConfigError("--planner astar needs --scenario (A* plans on the scenario's occupancy grid)")
        image = read_image(args.image)
        start, goal = parse_pixel(args.start, "start"), parse_pixel(args.goal, "goal")
        check_start_goal_px(start, goal, image)
        camera = parse_camera(args.camera, image)
        planner = load_diffusion_planner(args, camera.pixels_to_metres if camera else None)
        plan = planner.plan(image, start, goal)
        metrics = {}
        altitude = 1.0
    summary = write_plan_outputs(args.out, plan, image, altitude, metrics)
    emit_result(
        args,
        {"out_dir": str(args.out), **summary},
        f"wrote {Path(args.out) / 'path.csv'}, overlay.png, plan.json "
        f"({summary['num_waypoints']} waypoints, {plan.inference_ms:.0f} ms)",
    )
    if not plan.valid:
        print(f"impdiff: plan invalid: {plan.failure_reason}", file=sys.stderr)
        return 1
    return 0
