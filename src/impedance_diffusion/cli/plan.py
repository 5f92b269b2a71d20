"""CLI handler of `impdiff plan`: A* on a scenario, or the diffusion planner on a scenario or an image."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from impedance_diffusion.assets import TOPVIEW_CHECKPOINT
from impedance_diffusion.errors import ConfigError, InputError
from impedance_diffusion.planning.base import Plan
from impedance_diffusion.planning.metrics import compute_path_metrics
from impedance_diffusion.planning.outputs import write_plan_outputs
from impedance_diffusion.planning.scenario_planning import plan_astar, scenario_camera, start_goal_px
from impedance_diffusion.world.camera import OrthoTopCamera
from impedance_diffusion.world.render import render_topview
from impedance_diffusion.world.scenario import Scenario
from impedance_diffusion.world.scenario_io import load_scenario


def add_diffusion_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("diffusion planner")
    group.add_argument("--checkpoint", default=str(TOPVIEW_CHECKPOINT), help="checkpoint folder")
    group.add_argument("--scheduler", choices=("ddim", "dpm_solver", "ddpm"), default=None)
    group.add_argument("--steps", type=int, default=None, help="denoising steps (ddpm reference: 100)")
    group.add_argument("--candidates", type=int, default=None, help="candidates sampled per query")
    group.add_argument("--seed", type=int, default=0)


def load_diffusion_planner(args: argparse.Namespace, pixels_to_metres=None):
    """The diffusion planner from ``--checkpoint`` with the sampler overrides given on the command line."""
    from dataclasses import replace

    from impedance_diffusion.planning.diffusion.model import sampler_defaults
    from impedance_diffusion.planning.diffusion.planner import DiffusionPlanner

    sampler = sampler_defaults(args.checkpoint)
    overrides = {"seed": args.seed}
    if args.scheduler is not None:
        overrides["scheduler"] = args.scheduler
        if args.scheduler == "ddpm" and args.steps is None:
            overrides["num_steps"] = 100
    if args.steps is not None:
        overrides["num_steps"] = args.steps
    if args.candidates is not None:
        overrides["num_candidates"] = args.candidates
    try:
        sampler = replace(sampler, **overrides)
    except TypeError as exc:
        raise ConfigError(f"sampler settings: {exc}") from None
    return DiffusionPlanner.from_pretrained(
        args.checkpoint, sampler=sampler, pixels_to_metres=pixels_to_metres
    )


def parse_pixel(text: str | None, name: str) -> tuple[float, float]:
    if text is None:
        raise InputError(f"--{name} u,v is required with --image")
    try:
        u, v = (float(part) for part in text.split(","))
    except ValueError:
        raise InputError(f"--{name} = {text!r}: expected two numbers 'u,v'") from None
    return u, v


def read_image(path: str) -> np.ndarray:
    """Read an image file as RGB uint8 (H, W, 3); RGBA, greyscale, palette and 16-bit images are converted."""
    try:
        with Image.open(path) as img:
            img.load()
            if img.mode in ("I;16", "I;16B", "I;16L", "I"):
                arr = np.asarray(img, dtype=np.float64)
                arr = (255.0 * arr / max(float(arr.max()), 1.0)).astype(np.uint8)
                return np.stack([arr] * 3, axis=-1)
            return np.asarray(img.convert("RGB"), dtype=np.uint8)
    except FileNotFoundError:
        raise InputError(f"{path}: image file not found") from None
    except (UnidentifiedImageError, OSError) as exc:
        raise InputError(f"{path}: not a readable image ({exc})") from None


def plan_scenario(scenario: Scenario, planner_name: str, args: argparse.Namespace) -> tuple[Plan, np.ndarray]:
    """Plan on a scenario; returns the plan and the 64x64 image it was planned on."""
    camera = scenario_camera(scenario, 64)
    image = render_topview(scenario, camera)
    if planner_name == "astar":
        return plan_astar(scenario), image
    planner = load_diffusion_planner(args, camera.pixels_to_metres)
    start_px, goal_px = start_goal_px(scenario, camera)
    return planner.plan(image, tuple(start_px), tuple(goal_px)), image


def cmd_plan(args: argparse.Namespace) -> int:
    if args.scenario is not None:
        scenario = load_scenario(args.scenario)
        plan, image = plan_scenario(scenario, args.planner, args)
        reference = plan_astar(scenario).path_m
        metrics = compute_path_metrics(
            plan.path_m, scenario.goal_m, scenario.clearance_fn(), reference
        ).to_dict()
        altitude = scenario.arena.altitude_m
    else:
        if args.planner != "diffusion":
            raise ConfigError("--planner astar needs --scenario (A* plans on the scenario's occupancy grid)")
        image = read_image(args.image)
        start, goal = parse_pixel(args.start, "start"), parse_pixel(args.goal, "goal")
        camera = _camera_from_arg(args.camera, image)
        planner = load_diffusion_planner(args, camera.pixels_to_metres if camera else None)
        plan = planner.plan(image, start, goal)
        metrics = {}
        altitude = 1.0
    summary = write_plan_outputs(args.out, plan, image, altitude, metrics)
    print(
        f"wrote {Path(args.out) / 'path.csv'}, overlay.png, plan.json "
        f"({summary['num_waypoints']} waypoints, {plan.inference_ms:.0f} ms)"
    )
    return 0


def _camera_from_arg(text: str | None, image: np.ndarray) -> OrthoTopCamera | None:
    if text is None:
        return None
    kind, _, rest = text.partition(":")
    if kind != "ortho":
        raise ConfigError(f"--camera = {text!r}: expected 'ortho:WIDTH_M,HEIGHT_M'")
    try:
        width_m, height_m = (float(v) for v in rest.split(","))
    except ValueError:
        raise ConfigError(f"--camera = {text!r}: expected 'ortho:WIDTH_M,HEIGHT_M'") from None
    return OrthoTopCamera(width_m, height_m, image.shape[1], image.shape[0])
