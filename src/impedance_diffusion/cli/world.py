"""CLI handlers of the world verbs: scenario validate / render, data generate."""

from __future__ import annotations

import argparse
import io

import numpy as np
from PIL import Image

from impedance_diffusion.atomic_io import write_bytes_atomic
from impedance_diffusion.errors import ConfigError, ImpedanceDiffusionError
from impedance_diffusion.world.camera import OrthoTopCamera, PinholeCeilingCamera
from impedance_diffusion.world.render import render_topview
from impedance_diffusion.world.scenario_io import load_scenario


def cmd_scenario_validate(args: argparse.Namespace) -> int:
    failures = 0
    for path in args.files:
        try:
            scenario = load_scenario(path)
        except ImpedanceDiffusionError as exc:
            print(f"impdiff: error: {exc}")
            failures += 1
            continue
        print(
            f"{path}: ok ({len(scenario.obstacles)} obstacles, {'dynamic' if scenario.is_dynamic else 'static'})"
        )
    return 2 if failures else 0


def save_png(path: str, image: np.ndarray) -> None:
    """Write an RGB uint8 image as PNG atomically."""
    buffer = io.BytesIO()
    Image.fromarray(image).save(buffer, format="PNG")
    write_bytes_atomic(path, buffer.getvalue())


def cmd_scenario_render(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.file)
    if args.size < 8 or args.size > 4096:
        raise ConfigError(f"--size = {args.size}: must be in [8, 4096]")
    if args.camera == "ortho":
        camera = OrthoTopCamera(scenario.arena.width_m, scenario.arena.height_m, args.size, args.size)
    else:
        centre = (scenario.arena.width_m / 2, scenario.arena.height_m / 2)
        camera = PinholeCeilingCamera(centre_m=centre)
    save_png(args.out, render_topview(scenario, camera))
    print(f"wrote {args.out}")
    return 0


def cmd_data_generate(args: argparse.Namespace) -> int:
    from impedance_diffusion.data.generate import DEFAULT_SPLIT_SIZES, GenerateConfig, generate_split

    splits = list(DEFAULT_SPLIT_SIZES) if args.split == "all" else [args.split]
    for split in splits:
        n = args.n if args.n is not None else DEFAULT_SPLIT_SIZES[split]
        config = GenerateConfig(split, n, seed=args.seed, shard_size=args.shard_size, workers=args.workers)
        manifest = generate_split(args.out, config)
        print(
            f"{args.out}/{split}: {manifest['num_samples']} samples in {manifest['num_shards']} shards "
            f"(mix {manifest['scene_mix']})"
        )
    return 0
