"""Flat-look detector F1 of one or more detector checkpoints on the same held-out renders.

The renders of ``impdiff eval rag``'s detector row and of ``scripts/train_detector.py``'s evaluation: the mixed
arenas and floor plans (seed 20250917) and the palette arenas (seed 20250918), ``--images`` of each.

    PYTHONPATH=src python scripts/bench_detector_flat.py --images 1000 --detector shipped \
        --detector ~/.cache/impdiff/detector-photoreal/run3/final --out runs/eval/detector_flat.json
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

import torch

from impedance_diffusion.atomic_io import write_json_atomic
from impedance_diffusion.perception.detector_data import DetectorDataConfig
from impedance_diffusion.perception.detector_eval import DetectorEvalConfig, evaluate_detector
from impedance_diffusion.perception.embedded import EmbeddedReader

logger = logging.getLogger("bench_detector_flat")
KEYS = ("f1", "precision", "recall", "per_class_f1", "mean_position_error_m")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--detector", action="append", default=[], help="checkpoint folder or 'shipped'")
    parser.add_argument("--images", type=int, default=1000)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    torch.set_num_threads(args.threads)
    palette = DetectorDataConfig(floorplan_fraction=0.0, random_colour_prob=0.0)
    result = {}
    for name in args.detector or ["shipped"]:
        reader = (
            EmbeddedReader.from_pretrained() if name == "shipped" else EmbeddedReader.from_pretrained(name)
        )
        start = time.perf_counter()
        mixed = evaluate_detector(reader, DetectorEvalConfig(num_images=args.images)).to_dict()
        arenas = evaluate_detector(
            reader, DetectorEvalConfig(num_images=args.images, seed=20_250_918, data=palette)
        ).to_dict()
        result[name] = {
            "score_threshold": reader.decode.score_threshold,
            "held_out_mixed": {k: mixed[k] for k in KEYS},
            "held_out_palette_arenas": {k: arenas[k] for k in KEYS},
            "seconds": round(time.perf_counter() - start, 1),
        }
        logger.info("%s: mixed F1 %.4f, palette F1 %.4f", name, mixed["f1"], arenas["f1"])
    if args.out:
        write_json_atomic(args.out, result)
    print(json.dumps(result, indent=2))  # noqa: T201 - the script's report
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
