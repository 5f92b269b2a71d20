"""Render the shipped demo images: the paper's E6 as a photoreal ceiling camera sees it, and its empty arena.

Usage: python scripts/make_demo_images.py [--seed 3] [--out src/impedance_diffusion/data_files]

Writes ``e6_photoreal_1920x1080.jpg`` (the scene) and ``e6_photoreal_empty_1920x1080.jpg`` (the same camera,
floor, light and sensor without the obstacles: the ``--background`` of ``impdiff demo``), JPEG quality 90, through
the documented ``pinhole:4.4,78`` camera over the arena's centre
(:func:`~impedance_diffusion.scenes.photoreal.ceiling_shots.render_ceiling_shots`). The same seed gives the same
images.
"""

from __future__ import annotations

import argparse
import io
from pathlib import Path

from PIL import Image

from impedance_diffusion.assets import demo_scenario
from impedance_diffusion.atomic_io import write_bytes_atomic
from impedance_diffusion.scenes.photoreal.ceiling_shots import render_ceiling_shots, straight_down_pinhole
from impedance_diffusion.world.cameras import PinholeCeilingCamera
from impedance_diffusion.world.scenario_io import load_scenario

SCENE_FILE = "e6_photoreal_1920x1080.jpg"
EMPTY_FILE = "e6_photoreal_empty_1920x1080.jpg"


def _jpeg(image) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(image).save(buffer, format="JPEG", quality=90)
    return buffer.getvalue()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--out", default="src/impedance_diffusion/data_files")
    args = parser.parse_args()
    scenario = load_scenario(demo_scenario())
    centre = (scenario.arena.width_m / 2, scenario.arena.height_m / 2)
    shots = render_ceiling_shots(scenario, straight_down_pinhole(PinholeCeilingCamera(centre_m=centre)), args.seed)
    out = Path(args.out)
    write_bytes_atomic(out / SCENE_FILE, _jpeg(shots.scene))
    write_bytes_atomic(out / EMPTY_FILE, _jpeg(shots.empty))
    print(f"wrote {out / SCENE_FILE} and {out / EMPTY_FILE} (look: {shots.look['floors']})")


if __name__ == "__main__":
    main()
