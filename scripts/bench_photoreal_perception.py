"""Perception scored on held-out photoreal frames (``impdiff data generate --kind photoreal``).

Each frame is perceived by :func:`perceive_world` (what ``impdiff run`` perceives before it plans: the reader on
the rectified top view, the footprint step on the camera's own image, retrieval), with the frame's own camera
and arena, and scored like ``impdiff eval perception`` (:mod:`impedance_diffusion.evaluation.perception_eval`): the
true obstacles are the frame's scenario (the five classes and ``unknown`` clutter), their footprints exact on the
floor grid; the free floor is every seen cell outside them (floor distractors such as tape, cables and papers
are free floor).

    impdiff data generate --kind photoreal --split test --n 100 --shard-size 20 --seed 1 --out HELDOUT
    PYTHONPATH=src python scripts/bench_photoreal_perception.py --split HELDOUT/test --frames 100 \
        --out runs/eval/photoreal_perception.json [--detector CHECKPOINT_DIR] [--footprints floor-colour|DIR] \
        [--classifier CHECKPOINT_DIR]
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

import torch

from impedance_diffusion.atomic_io import write_json_atomic
from impedance_diffusion.data.photoreal_data import iter_split, record_scenario
from impedance_diffusion.evaluation.perception_eval import (
    FloorGrid,
    obstacle_objects,
    score_image,
    summarise_counts,
)
from impedance_diffusion.perception.crop_classifier import CropClassifier
from impedance_diffusion.perception.embedded import EmbeddedReader
from impedance_diffusion.perception.footprint_model import FootprintSegmenter
from impedance_diffusion.retrieval.retriever import Retriever
from impedance_diffusion.semantics.footprints import SegmentationConfig
from impedance_diffusion.semantics.world import PerceptionConfig, perceive_world
from impedance_diffusion.world.cameras import inside_image
from impedance_diffusion.world.scenario import Arena

logger = logging.getLogger("bench_photoreal_perception")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--split", type=Path, required=True, help="a photoreal split folder (held out)")
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--detector", default=None, help="detector checkpoint folder (default: the shipped)")
    parser.add_argument(
        "--footprints",
        default="learned",
        help="'learned' (the shipped footprint segmenter), 'floor-colour', or a footprint checkpoint folder",
    )
    parser.add_argument(
        "--classifier", default=None, help="crop classifier checkpoint folder (default: the shipped)"
    )
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="a PerceptionConfig field (number) for this run, e.g. class_size_margin_m=0.08 or "
        "segmentation.footprint_threshold=0.4",
    )
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    logging.getLogger("impedance_diffusion.pipeline").setLevel(logging.WARNING)
    torch.set_num_threads(args.threads)
    reader = (
        EmbeddedReader.from_pretrained(args.detector) if args.detector else EmbeddedReader.from_pretrained()
    )
    overrides = {name: float(value) for name, value in (item.split("=", 1) for item in args.set)}
    source = "floor-colour" if args.footprints == "floor-colour" else "learned"
    segmenter = (
        None
        if args.footprints in ("learned", "floor-colour")
        else FootprintSegmenter.from_pretrained(args.footprints)
    )
    nested = {
        k.split(".", 1)[1]: int(v) if k.endswith("_px") else v
        for k, v in overrides.items()
        if k.startswith("segmentation.")
    }
    flat = {k: v for k, v in overrides.items() if not k.startswith("segmentation.")}
    classifier = CropClassifier.from_pretrained(args.classifier) if args.classifier else None
    retriever = Retriever()
    config = PerceptionConfig(footprints=source, segmentation=SegmentationConfig(**nested), **flat)
    counts, times, frames = [], [], []
    for k, record in enumerate(iter_split(args.split)):
        if k >= args.frames:
            break
        arena = Arena(*record.arena_m)
        scenario = record_scenario(record.record, f"{args.split}: {record.record['image']}")
        grid = FloorGrid(arena.width_m, arena.height_m)
        cells_px = record.camera.metres_to_pixels(grid.points_m)
        floor = inside_image(cells_px, record.camera.width_px, record.camera.height_px)
        truth = obstacle_objects(scenario.obstacles, grid)
        start = time.perf_counter()
        world = perceive_world(
            record.image,
            record.camera,
            reader,
            retriever,
            arena,
            config,
            segmenter=segmenter,
            classifier=classifier,
        )
        times.append(time.perf_counter() - start)
        counts.append(score_image(truth, obstacle_objects(world.obstacles, grid), floor, grid))
        frames.append(
            {
                "image": record.record["image"],
                "true": len(truth),
                "perceived": len(world.obstacles),
                "bare_floor_obstacles": counts[-1]["bare_floor_obstacles"],
                "false_floor_share": round(counts[-1]["false_cells"] / max(counts[-1]["free_cells"], 1), 4),
            }
        )
    result = {
        "split": str(args.split),
        "frames": len(counts),
        "detector": args.detector or "shipped",
        "footprints": args.footprints,
        "classifier": args.classifier or "shipped",
        "perception_overrides": overrides,
        "seconds_per_frame": round(sum(times) / max(len(times), 1), 3),
        **summarise_counts(counts),
        "per_frame": frames,
    }
    text = json.dumps({k: v for k, v in result.items() if k != "per_frame"}, indent=2)
    if args.out:
        write_json_atomic(args.out, result)
    print(text)  # noqa: T201 - the script's report
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
