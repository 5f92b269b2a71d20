"""`impdiff demo`: the main job on the embedded defaults, the paper's E6 scenario end to end.

Renders E6, perceives it with the embedded reader and retrieves the impedance parameters (VLM-RAG), plans the
global path with the shipped diffusion checkpoint, and flies the swarm in the embedded simulator.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from impedance_diffusion.assets import demo_scenario
from impedance_diffusion.atomic_io import prepare_output_dir, write_json_atomic
from impedance_diffusion.cli.common import (
    add_diffusion_arguments,
    add_json_flag,
    add_planner_argument,
    emit_result,
    make_cli_planner,
    save_png,
    seeded_rng,
)
from impedance_diffusion.errors import InputError

DEMO_SCENARIO = demo_scenario()


def register(sub: argparse._SubParsersAction) -> None:
    """Register `demo`."""
    demo = sub.add_parser("demo", help="perceive, plan and fly the paper's E6 scenario (writes OUT/)")
    demo.add_argument("--out", default="out/demo", help="output folder")
    demo.add_argument("--scenario", default=str(DEMO_SCENARIO), help="scenario YAML")
    add_planner_argument(demo)
    demo.add_argument("--seed", type=int, default=0, help="flight seed")
    add_json_flag(demo)
    add_diffusion_arguments(demo, seed_option="--sampler-seed")
    demo.set_defaults(handler=cmd_demo)


def cmd_demo(args: argparse.Namespace) -> int:
    from impedance_diffusion.flight.loop import FlightConfig, fly
    from impedance_diffusion.pipeline import perceive_scenario
    from impedance_diffusion.planning.metrics import compute_path_metrics
    from impedance_diffusion.planning.outputs import write_plan_outputs
    from impedance_diffusion.planning.scenario_planning import (
        plan_on_scenario,
        planner_view,
        reference_plan,
        scenario_camera,
    )
    from impedance_diffusion.world.render import render_topview
    from impedance_diffusion.world.scenario_io import load_scenario

    rng = seeded_rng(args.seed)
    if not Path(args.scenario).is_file():
        raise InputError(f"{args.scenario}: demo scenario not found")
    out = prepare_output_dir(args.out, "--out folder")  # before any model is loaded
    scenario = load_scenario(args.scenario)
    planner = make_cli_planner(args)
    save_png(str(out / "scene.png"), render_topview(scenario, scenario_camera(scenario, 512)))

    perception = perceive_scenario(scenario)
    write_json_atomic(out / "perception.json", perception.to_dict())
    print("perceived:", ", ".join(f"{a.obstacle_name} -> {a.class_name}" for a in perception.assignments))

    plan = plan_on_scenario(planner, scenario)
    image, _ = planner_view(planner, scenario)
    metrics = compute_path_metrics(
        plan.path_m, scenario.goal_m, scenario.clearance_fn(), reference_plan(scenario).path_m
    )
    summary = write_plan_outputs(out, plan, image, scenario.arena.altitude_m, metrics.to_dict())
    print(
        f"planned ({plan.planner}): {summary['path_length_m']:.2f} m, collision ratio "
        f"{summary['collision_ratio']:.3f}, {plan.inference_ms:.0f} ms"
    )

    result = fly(scenario, plan.path_m, perception.parameters, FlightConfig(), out, rng)
    keys = ("success", "failure_reason", "time_to_goal_s", "collisions", "min_inter_drone_m")
    emit_result(
        args,
        {"out_dir": str(out), "perception": perception.to_dict(), "plan": summary, "flight": result.metrics},
        json.dumps({k: result.metrics.get(k) for k in keys}, indent=2)
        + f"\nwrote {out}/: scene.png, perception.json, overlay.png, path.csv, plan.json, trajectory.csv, "
        "metrics.json, top_view.png, time_series.png, flight.gif",
    )
    return 0 if result.success else 1
