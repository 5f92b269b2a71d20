"""`impdiff demo`: the main job on the embedded defaults: `impdiff run` on the shipped ceiling images of E6.

The package ships the paper's E6 as a photoreal ceiling camera sees it (``data_files/e6_photoreal_1920x1080.jpg``,
pinhole 4.4 m, 78 deg diagonal, with the same camera's empty arena ``e6_photoreal_empty_1920x1080.jpg``) and the
mission on it (``data_files/demo_mission.yaml``: images, camera, arena, start, goal). The demo rectifies the
image, perceives it with the embedded reader and the empty arena's change mask, retrieves the impedance
parameters (VLM-RAG), plans with the shipped diffusion checkpoint on the perceived world and flies the swarm in
the embedded simulator, with E6 as the simulator's ground truth.
"""

from __future__ import annotations

import argparse

from impedance_diffusion.assets import as_path, data_file, paper_scenarios_resource
from impedance_diffusion.cli.common import (
    add_diffusion_arguments,
    add_flight_arguments,
    add_json_flag,
    add_planner_argument,
)
from impedance_diffusion.errors import ConfigError

DEMO_MISSION = "demo_mission.yaml"
DEMO_KEYS = ("image", "camera", "arena_m", "start_m", "goal_m", "ground_truth")


def register(sub: argparse._SubParsersAction) -> None:
    """Register `demo`."""
    demo = sub.add_parser(
        "demo",
        help="impdiff run on the shipped ceiling images of the paper's E6 (perceive, plan, fly; writes OUT/)",
    )
    demo.add_argument("--out", default="out/demo", help="output folder")
    add_planner_argument(demo)
    demo.add_argument("--seed", type=int, default=0, help="flight seed")
    add_flight_arguments(demo)
    add_json_flag(demo)
    add_diffusion_arguments(demo, seed_option="--sampler-seed")
    demo.set_defaults(handler=cmd_demo, out_record="metrics.json")


def demo_mission() -> dict:
    """The shipped demo mission: ``image`` and ``ground_truth`` as file paths, the rest as in the file."""
    from impedance_diffusion.yaml_io import read_yaml

    path = data_file(DEMO_MISSION)
    mission = read_yaml(path, what="demo mission")
    missing = [key for key in DEMO_KEYS if key not in mission]
    if missing:
        raise ConfigError(f"{path}: missing {', '.join(missing)}")
    mission["image"] = str(data_file(mission["image"]))
    if mission.get("background") is not None:
        mission["background"] = str(data_file(mission["background"]))
    mission["ground_truth"] = str(as_path(paper_scenarios_resource() / mission["ground_truth"]))
    return mission


def cmd_demo(args: argparse.Namespace) -> int:
    from impedance_diffusion.cli.run import run_image_mission

    mission = demo_mission()
    args.start, args.start_px = ",".join(map(str, mission["start_m"])), None
    args.goal, args.goal_px = ",".join(map(str, mission["goal_m"])), None
    args.arena = ",".join(map(str, mission["arena_m"]))
    args.altitude_m, args.backend, args.swarm, args.followers, args.dry_run = 1.0, "sim", None, None, False
    args.background = mission.get("background")
    return run_image_mission(args, mission["image"], mission["camera"], mission["ground_truth"])
