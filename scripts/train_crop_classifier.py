"""Train the embedded crop classifier, evaluate it and (optionally) install it as the shipped checkpoint.

The crops are floor windows around every obstacle of photoreal frames (``impdiff data generate --kind photoreal
--split train --n 6000 --shard-size 50 --seed 0``, TRAIN) and of flat-look renders (the package's own look),
scored on windows of a split never trained on (``--split val --n 200 --shard-size 20 --seed 2``, VAL):

    python scripts/train_crop_classifier.py --out RUN --threads 1 --photoreal-dir TRAIN --eval-dir VAL \
        --image-size-px 96 --steps 2500 [--install]

A run stopped by ``--max-wall-s`` (or killed) resumes from ``RUN/last`` when the same command is run again (the
crops are rebuilt from the split and the seed, so they are the same).
"""

from __future__ import annotations

import argparse
import json
import logging
import shutil
import sys
from pathlib import Path

import numpy as np
import torch

from impedance_diffusion.perception.crop_classifier import CropClassifierConfig
from impedance_diffusion.perception.crop_data import flat_look_crops, load_photoreal_crops
from impedance_diffusion.perception.crop_train import CropTrainConfig, train_crop_classifier

REPO = Path(__file__).resolve().parents[1]
SHIPPED = REPO / "src" / "impedance_diffusion" / "checkpoints" / "crop_classifier"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="run folder (resumed when it holds last/)")
    parser.add_argument("--photoreal-dir", type=Path, required=True, help="photoreal split to train on")
    parser.add_argument("--eval-dir", type=Path, default=None, help="photoreal split scored while training")
    parser.add_argument("--frames", type=int, default=None, help="use at most this many training frames")
    parser.add_argument(
        "--flat-scenes", type=int, default=1200, help="flat-look renders whose obstacles join"
    )
    parser.add_argument("--flat-seed", type=int, default=7)
    parser.add_argument("--eval-seed", type=int, default=2, help="the held-out crops' centre offsets")
    parser.add_argument("--image-size-px", type=int, default=CropClassifierConfig.image_size_px)
    parser.add_argument("--steps", type=int, default=CropTrainConfig.steps)
    parser.add_argument("--batch-size", type=int, default=CropTrainConfig.batch_size)
    parser.add_argument("--learning-rate", type=float, default=CropTrainConfig.learning_rate)
    parser.add_argument("--seed", type=int, default=CropTrainConfig.seed)
    parser.add_argument("--eval-every-steps", type=int, default=CropTrainConfig.eval_every_steps)
    parser.add_argument("--max-wall-s", type=float, default=None)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--install", action="store_true", help=f"copy the final checkpoint to {SHIPPED}")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s", stream=sys.stderr)
    torch.set_num_threads(args.threads)
    model = CropClassifierConfig(image_size_px=args.image_size_px)
    window = (model.window_m, model.image_size_px)
    photoreal = load_photoreal_crops(args.photoreal_dir, *window, seed=args.seed, limit=args.frames)
    flat = flat_look_crops(args.flat_scenes, *window, seed=args.flat_seed)
    train = (np.concatenate([photoreal[0], flat[0]]), np.concatenate([photoreal[1], flat[1]]))
    held_out = load_photoreal_crops(args.eval_dir, *window, seed=args.eval_seed) if args.eval_dir else None
    config = CropTrainConfig(
        steps=args.steps,
        batch_size=args.batch_size,
        learning_rate=args.learning_rate,
        seed=args.seed,
        eval_every_steps=args.eval_every_steps,
        max_wall_s=args.max_wall_s,
    )
    extra = {
        "photoreal_dir": args.photoreal_dir.name,
        "frames": args.frames,
        "photoreal_crops": int(len(photoreal[0])),
        "flat_scenes": args.flat_scenes,
        "flat_crops": int(len(flat[0])),
        "eval_dir": args.eval_dir.name if args.eval_dir else None,
    }
    final = train_crop_classifier(args.out, train, config, model, held_out, extra)
    meta = json.loads((final / "config.json").read_text())
    print(json.dumps(meta["extra"].get("held_out_eval"), indent=2))  # noqa: T201 - the script's report
    if args.install:
        if SHIPPED.exists():
            shutil.rmtree(SHIPPED)
        shutil.copytree(final, SHIPPED)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
