"""Train the embedded footprint segmenter, evaluate it and (optionally) install it as the shipped checkpoint.

The shipped checkpoint (src/impedance_diffusion/checkpoints/footprints) came from three resumed stages, each
started from the one before (``--init-from``), on photoreal frames of ``impdiff data generate --kind photoreal
--split train --n 6000 --shard-size 50 --seed 0`` (TRAIN) and flat-look renders, scored on ``--split test --n
100 --shard-size 20 --seed 1`` (HELDOUT, never trained on):

    python scripts/train_footprints.py --out RUN1 --threads 1 --steps 800 --eval-every-steps 400 \
        --photoreal-dir FIRST_11_SHARDS --eval-dir HELDOUT
    python scripts/train_footprints.py --out RUN2 --threads 1 --steps 3000 --eval-every-steps 500 \
        --photoreal-dir FIRST_55_SHARDS --eval-dir HELDOUT --init-from RUN1/final    # stopped at step 2100
    python scripts/train_footprints.py --out RUN3 --threads 1 --steps 3000 --eval-every-steps 500 \
        --floor-weight 0.3 --photoreal-dir TRAIN --eval-dir HELDOUT --init-from RUN2/last/model --install

A run stopped by ``--max-wall-s`` (or killed) resumes from ``RUN/last`` when the same command is run again.
"""

from __future__ import annotations

import argparse
import json
import logging
import shutil
import sys
from pathlib import Path

import torch

from impedance_diffusion.perception.detector_data import DetectorDataConfig
from impedance_diffusion.perception.footprint_train import FootprintTrainConfig, train_footprints

REPO = Path(__file__).resolve().parents[1]
SHIPPED = REPO / "src" / "impedance_diffusion" / "checkpoints" / "footprints"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="run folder (resumed when it holds last/)")
    parser.add_argument("--steps", type=int, default=FootprintTrainConfig.steps)
    parser.add_argument("--batch-size", type=int, default=FootprintTrainConfig.batch_size)
    parser.add_argument("--learning-rate", type=float, default=FootprintTrainConfig.learning_rate)
    parser.add_argument("--seed", type=int, default=FootprintTrainConfig.seed)
    parser.add_argument("--floor-weight", type=float, default=FootprintTrainConfig.floor_weight)
    parser.add_argument(
        "--image-size-px",
        type=int,
        default=DetectorDataConfig.image_size_px,
        help="side of the top view the segmenter reads (photoreal labels are rasterised at it)",
    )
    parser.add_argument("--photoreal-dir", default=None, help="photoreal split whose frames join the renders")
    parser.add_argument("--photoreal-fraction", type=float, default=FootprintTrainConfig.photoreal_fraction)
    parser.add_argument("--init-from", default=None, help="footprint checkpoint to start from")
    parser.add_argument("--eval-dir", default=None, help="held-out photoreal split")
    parser.add_argument("--eval-frames", type=int, default=FootprintTrainConfig.eval_frames)
    parser.add_argument("--eval-every-steps", type=int, default=FootprintTrainConfig.eval_every_steps)
    parser.add_argument("--max-wall-s", type=float, default=None)
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    parser.add_argument("--install", action="store_true", help=f"copy the result to {SHIPPED}")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    if args.threads:
        torch.set_num_threads(args.threads)
    config = FootprintTrainConfig(
        steps=args.steps,
        batch_size=args.batch_size,
        learning_rate=args.learning_rate,
        seed=args.seed,
        floor_weight=args.floor_weight,
        photoreal_dir=args.photoreal_dir,
        photoreal_fraction=args.photoreal_fraction,
        init_from=args.init_from,
        eval_dir=args.eval_dir,
        eval_frames=args.eval_frames,
        eval_every_steps=args.eval_every_steps,
        max_wall_s=args.max_wall_s,
        data=DetectorDataConfig(image_size_px=args.image_size_px),
    )
    final = train_footprints(args.out, config, extra={"command": " ".join(sys.argv)})
    meta = json.loads((final / "config.json").read_text())
    print(
        json.dumps(
            {
                "final": str(final),
                "step": meta["extra"]["global_step"],
                "eval": meta["extra"]["held_out_eval"],
            }
        )
    )
    if args.install:
        if meta["extra"]["global_step"] < args.steps:
            print(
                "not installed: the run has not finished (run the command again to resume)", file=sys.stderr
            )
            return 1
        if SHIPPED.exists():
            shutil.rmtree(SHIPPED)
        shutil.copytree(final, SHIPPED)
        print(f"installed {SHIPPED}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
