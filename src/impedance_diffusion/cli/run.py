"""`impdiff run`: the main job, image first: one top-view image and its camera -> the swarm flies the arena.

``impdiff run --image IMG --camera SPEC --start X,Y --goal X,Y --out DIR`` rectifies the image to the arena's
top view, perceives the obstacles and retrieves their impedance parameters, plans the global path and flies
it (:func:`impedance_diffusion.pipeline.run_mission`). The arena is ``--arena W,H`` when given, else what the
camera spec names (an ortho view's coverage, a pinhole's floor footprint, a file's ``arena_m``) or the
``--ground-truth`` scenario's. With ``--backend sim`` and no ``--ground-truth`` the perceived world is also the
simulated one (``mission.json``: ``ground_truth: "perceived"``).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from impedance_diffusion.atomic_io import prepare_output_dir
from impedance_diffusion.cli.common import (
    add_background_argument,
    add_database_arguments,
    add_diffusion_arguments,
    add_flight_arguments,
    add_json_flag,
    add_planner_argument,
    add_reader_arguments,
    diffusion_settings,
    emit_result,
    flight_config,
    image_camera_and_arena,
    make_retriever,
    make_scene_reader,
    mission_validity_options,
    parse_pair,
    parse_pixel,
    read_background,
    read_image,
    seeded_rng,
)
from impedance_diffusion.errors import ConfigError, InputError

BACKENDS = ("sim", "crazyflow", "crazyflie")
DEFAULT_VIDEO_FPS = 4.0


def register(sub: argparse._SubParsersAction) -> None:
    """Register `run`."""
    run = sub.add_parser("run", help="the main job: one top-view image -> perceive, plan and fly the arena")
    run.add_argument("--image", required=True, help="top-view image of the arena (PNG/JPEG)")
    run.add_argument(
        "--camera",
        required=True,
        help="the camera that took it: 'ortho:W_M,H_M', 'pinhole:HEIGHT_M,FOV_DEG', 'homography:FILE.yaml' "
        "or 'calib:FILE.yaml' (docs/cameras.md)",
    )
    add_background_argument(run)
    add_mission_arguments(run)
    add_planner_argument(run)
    run.add_argument(
        "--ground-truth",
        default=None,
        help="scenario YAML the simulator takes as the true world (default: the perceived world is simulated)",
    )
    run.add_argument(
        "--video",
        default=None,
        help="folder of the same camera's frames during the flight (PNG/JPEG in name order, frame 0 at the "
        "start): the perceived humans are tracked in it (default: the --ground-truth's simulated video; "
        "neither: humans are flown around where the image shows them)",
    )
    run.add_argument(
        "--video-fps", type=float, default=None, help="frames per second of --video (default: 4.0)"
    )
    add_reader_arguments(run)
    add_database_arguments(run)
    add_json_flag(run)
    add_diffusion_arguments(run, seed_option="--sampler-seed")
    run.add_argument(
        "--plan-on",
        choices=("perceived", "image"),  # pipeline.PLAN_INPUTS (the CLI stays light to import)
        default=None,
        help="what the diffusion planner plans on: 'perceived' (default: the perceived world drawn in the look "
        "the planner was trained on) or 'image' (the rectified camera image itself)",
    )
    run.set_defaults(handler=cmd_run, out_record="metrics.json")


def add_mission_arguments(parser: argparse.ArgumentParser) -> None:
    """Start, goal, arena, backend, swarm and flight options of `run` (and `demo`)."""
    ends = parser.add_argument_group("mission (metres on the floor, or pixels of the image)")
    start = ends.add_mutually_exclusive_group(required=True)
    start.add_argument("--start", help="start 'X,Y' in metres")
    start.add_argument("--start-px", help="start 'U,V' in image pixels")
    goal = ends.add_mutually_exclusive_group(required=True)
    goal.add_argument("--goal", help="goal 'X,Y' in metres")
    goal.add_argument("--goal-px", help="goal 'U,V' in image pixels")
    ends.add_argument("--arena", default=None, help="arena 'W_M,H_M' (default: the camera spec's)")
    ends.add_argument("--altitude-m", type=float, default=1.0, help="flight altitude in metres")
    parser.add_argument("--backend", choices=BACKENDS, default="sim", help="what flies the swarm")
    parser.add_argument(
        "--swarm",
        default=None,
        help="swarm file (swarm.yaml, docs/hardware.md); needed by --backend crazyflie",
    )
    parser.add_argument(
        "--followers", type=int, default=None, help="follower count in simulation (default: 2)"
    )
    parser.add_argument(
        "--dry-run", action="store_true", help="--backend crazyflie without the radio (setpoints.csv)"
    )
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--seed", type=int, default=0, help="flight seed (start jitter, sensor noise)")
    add_flight_arguments(parser)


def _end_m(args: argparse.Namespace, name: str, camera) -> tuple[float, float]:
    metres = parse_pair(getattr(args, name), f"--{name}")
    if metres is not None:
        return metres
    import numpy as np

    pixel = parse_pixel(getattr(args, f"{name}_px"), f"{name}-px")
    point = camera.pixels_to_metres(np.array([pixel]))[0]
    if not np.isfinite(point).all():
        raise InputError(f"--{name}-px = {pixel[0]:g},{pixel[1]:g}: this pixel does not see the floor")
    return float(point[0]), float(point[1])


def _swarm(args: argparse.Namespace, ground_truth):
    """The swarm settings (None: the ground truth's or the default) and the swarm file (or None)."""
    from impedance_diffusion.world.scenario import SwarmSettings

    swarm_file = None
    if args.swarm is not None:
        from impedance_diffusion.backends.crazyflie import load_swarm_file

        swarm_file = load_swarm_file(args.swarm)
    if args.followers is not None:
        if not 0 <= args.followers <= 64:
            raise ConfigError(f"--followers = {args.followers}: must be in [0, 64]")
        if swarm_file is not None and swarm_file.num_drones != 1 + args.followers:
            raise ConfigError(
                f"--swarm {args.swarm}: {swarm_file.num_drones} drones, --followers asks for {args.followers}"
            )
        return SwarmSettings(num_followers=args.followers), swarm_file
    if swarm_file is not None:
        return SwarmSettings(num_followers=swarm_file.num_drones - 1), swarm_file
    return (ground_truth.swarm if ground_truth is not None else None), None


def _backend(args: argparse.Namespace, swarm_file, ground_truth=None, swarm=None, arena=None):
    """None (the embedded simulator) or the backend ``--backend`` names (a swarm file is checked against
    ``arena``, the mission's)."""
    if args.backend == "sim":
        if args.dry_run:
            raise ConfigError("--dry-run needs --backend crazyflie")
        return None
    if args.backend == "crazyflow":
        if args.dry_run or swarm_file is not None:
            raise ConfigError("--swarm and --dry-run need --backend crazyflie")
        if ground_truth is None:
            raise ConfigError(
                "--backend crazyflow needs --ground-truth SCENARIO.yaml (the world it simulates)"
            )
        from dataclasses import replace

        from impedance_diffusion.backends.crazyflow_backend import CrazyflowBackend

        return CrazyflowBackend(ground_truth if swarm is None else replace(ground_truth, swarm=swarm))
    if swarm_file is None:
        raise ConfigError("--backend crazyflie needs --swarm swarm.yaml")
    from impedance_diffusion.backends.crazyflie import CrazyflieBackend
    from impedance_diffusion.backends.crazyflie.swarm_file import check_swarm_for_mission
    from impedance_diffusion.control.formation import FormationConfig

    if arena is not None:
        check_swarm_for_mission(swarm_file, arena, args.swarm, FormationConfig().min_separation_m)
    setpoints = Path(args.out) / "setpoints.csv"
    return CrazyflieBackend(swarm_file, dry_run=args.dry_run, setpoints_csv=setpoints, arena=arena)


def run_image_mission(
    args: argparse.Namespace, image_path: str, camera_spec: str, ground_truth_path: str | None
):
    """Parse the mission options, run :func:`~impedance_diffusion.pipeline.run_mission`, report; the exit code."""
    from impedance_diffusion.pipeline import MissionConfig, check_mission_points, run_mission
    from impedance_diffusion.world.rectify import check_camera_covers
    from impedance_diffusion.world.scenario_io import load_scenario

    rng = seeded_rng(args.seed)
    prepare_output_dir(args.out, "--out folder")  # before any model is loaded or flight flown
    ground_truth = load_scenario(ground_truth_path) if ground_truth_path is not None else None
    image = read_image(image_path)
    background = read_background(getattr(args, "background", None), image, image_path)
    if not (math.isfinite(args.altitude_m) and 0 < args.altitude_m <= 10):
        raise ConfigError(f"--altitude-m = {args.altitude_m:g}: must be in (0, 10]")
    camera, arena = image_camera_and_arena(camera_spec, image, args.arena, ground_truth, args.altitude_m)
    arena_m = (arena.width_m, arena.height_m)
    start, goal = _end_m(args, "start", camera), _end_m(args, "goal", camera)
    check_mission_points(arena, start, goal)  # the cheap checks before any model is loaded
    check_camera_covers(camera, arena_m)
    swarm, swarm_file = _swarm(args, ground_truth)
    backend = _backend(args, swarm_file, ground_truth, swarm, arena)
    checkpoint, sampler = diffusion_settings(args)
    config = MissionConfig(
        planner=args.planner,
        reader=getattr(args, "reader", "default"),
        footprints=getattr(args, "footprints", "learned"),
        flight=flight_config(args),
        checkpoint=checkpoint,
        sampler=sampler,
        **mission_validity_options(args),
        **({} if getattr(args, "plan_on", None) is None else {"plan_on": args.plan_on}),
    )
    video = None
    if getattr(args, "video", None) is not None:
        from impedance_diffusion.world.image_sequence import ImageSequence

        fps_hz = DEFAULT_VIDEO_FPS if args.video_fps is None else args.video_fps
        video = (ImageSequence(args.video, fps_hz, (image.shape[1], image.shape[0])), camera)
    elif getattr(args, "video_fps", None) is not None:
        raise ConfigError("--video-fps is the rate of --video: give the video folder too")
    reader = make_scene_reader(args) if hasattr(args, "model_id") else None
    retriever = make_retriever(args) if hasattr(args, "database") else None
    result = run_mission(
        image,
        camera,
        start,
        goal,
        config,
        arena=arena,
        reader=reader,
        retriever=retriever,
        backend=backend,
        swarm=swarm,
        ground_truth=ground_truth,
        video=video,
        out_dir=args.out,
        rng=rng,
        background=background,
    )
    metrics = result.flight.metrics
    keys = ("success", "failure_reason", "time_to_goal_s", "collisions", "min_inter_drone_m")
    brief = {k: metrics.get(k) for k in keys} | {"ground_truth": result.ground_truth}
    emit_result(
        args,
        {
            "out_dir": str(args.out),
            "ground_truth": result.ground_truth,
            "arena_m": list(arena_m),
            "start_m": list(start),
            "goal_m": list(goal),
            "perception": result.perception,
            "flight": metrics,
        },
        json.dumps(brief, indent=2)
        + f"\nwrote {args.out}/: scene.png, perception.json, overlay.png, path.csv, plan.json, trajectory.csv, "
        "metrics.json, mission.json and plots",
    )
    return 0 if result.flight.success else 1


def cmd_run(args: argparse.Namespace) -> int:
    return run_image_mission(args, args.image, args.camera, args.ground_truth)
