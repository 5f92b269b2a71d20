"""Train the embedded obstacle detector, evaluate it and (optionally) install it as the shipped checkpoint.

The shipped checkpoint (src/impedance_diffusion/checkpoints/detector) is the flat-look detector of

    OMP_NUM_THREADS=1 python scripts/train_detector.py --out runs/detector --threads 1 --max-wall-s 1560 \
        --no-early-stop --install --no-progress

fine-tuned twice on photoreal frames (1,700 frames: the first 34 shards of ``impdiff data generate --kind
photoreal --split train --n 6000 --shard-size 50 --seed 0``; held out: ``--split test --n 100 --shard-size 20
--seed 1``), each stage started from the one before (``--init-from``) and its provenance in ``config.json``:

    python scripts/train_detector.py --out RUN2 --threads 1 --steps 1500 --no-early-stop --no-progress \
        --photoreal-dir TRAIN --photoreal-fraction 0.6 --photoreal-eval-dir HELDOUT --photoreal-eval-images 100 \
        --init-from src/impedance_diffusion/checkpoints/detector --eval-every-steps 250 \
        --checkpoint-every-steps 50 --eval-images 100 --class-loss-weight human=2
    python scripts/train_detector.py --out RUN3 --threads 1 --steps 1500 --learning-rate 0.001 --no-early-stop \
        --no-progress --photoreal-dir TRAIN --photoreal-fraction 0.5 --photoreal-eval-dir HELDOUT \
        --photoreal-eval-images 100 --init-from RUN2/final --eval-every-steps 500 --checkpoint-every-steps 50 \
        --eval-images 300 --class-loss-weight human=2

and then four more times on all 6,000 frames of that split (TRAIN6K), each from the stage before:

    python scripts/train_detector.py --out RUN4 --threads 1 --steps 2500 --learning-rate 0.001 --no-early-stop \
        --no-progress --photoreal-dir TRAIN6K --photoreal-fraction 0.6 --photoreal-eval-dir HELDOUT \
        --photoreal-eval-images 100 --init-from RUN3/final --eval-every-steps 500 --checkpoint-every-steps 50 \
        --eval-images 300 --class-loss-weight human=2
    # RUN5: --steps 3000 --learning-rate 0.0005 --photoreal-fraction 0.6 --init-from RUN4/final
    # RUN6: --steps 3000 --learning-rate 0.0003 --photoreal-fraction 0.7 --init-from RUN5/final
    # RUN7: --steps 3000 --learning-rate 0.0002 --photoreal-fraction 0.8 --init-from RUN6/final
    #       (RUN5-7 also --eval-every-steps 1000 --checkpoint-every-steps 100)

``RUN7/final`` was copied into the package with the score threshold 0.35 (validation's best is 0.40; the
choice and the evaluation are in its ``config.json`` and docs/benchmarks.md, measured with
``scripts/bench_detector_flat.py`` and ``scripts/bench_photoreal_perception.py``).

Training on photoreal frames as well (``impdiff data generate --kind photoreal``) adds ``--photoreal-dir`` (a
six-class detector: the five and ``unknown``), ``--photoreal-eval-dir`` for held-out frames and ``--init-from``
to start from a checkpoint's matching tensors.

Training resumes from ``<out>/last`` when run again with the same settings (``--max-wall-s`` may change),
so a wall-time limited run can be continued by repeating the command. After training the script picks the
score threshold with the best F1 on validation renders (the seed of training's own evaluations), evaluates the
final model on test renders (a seed training never uses) and on the 20 paper scenarios, writes
``<out>/evaluation.json`` and, with ``--install``, copies the checkpoint into the package with the evaluation
in its ``config.json`` ``extra``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import shutil
import sys
from pathlib import Path

import torch

from impedance_diffusion.assets import DETECTOR_CHECKPOINT
from impedance_diffusion.perception.detector_data import DetectorDataConfig
from impedance_diffusion.perception.detector_eval import (
    DetectorEvalConfig,
    check_scenarios,
    evaluate_detector,
    evaluate_thresholds,
)
from impedance_diffusion.perception.detector_model import DetectorConfig, read_checkpoint_config
from impedance_diffusion.perception.detector_train import DetectorTrainConfig, train_detector
from impedance_diffusion.perception.embedded import EmbeddedReader
from impedance_diffusion.scenes.photoreal import PHOTOREAL_CLASSES

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "scenarios" / "paper"


THRESHOLDS = (0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6)


def _pick_threshold(reader: EmbeddedReader, config: DetectorTrainConfig, images: int) -> tuple[float, dict]:
    """The score threshold with the best F1 on validation renders (training's eval seed, not the test's)."""
    results = evaluate_thresholds(
        reader, THRESHOLDS, DetectorEvalConfig(num_images=images, seed=config.eval_seed, data=config.data)
    )
    best = max(THRESHOLDS, key=lambda t: (round(results[t].f1, 4), -abs(t - config.decode.score_threshold)))
    return best, {str(t): round(r.f1, 5) for t, r in results.items()}


def _evaluate(reader: EmbeddedReader, images: int) -> dict:
    mixed = evaluate_detector(reader, DetectorEvalConfig(num_images=images))
    arenas = evaluate_detector(
        reader,
        DetectorEvalConfig(
            num_images=images,
            seed=20_250_918,
            data=DetectorDataConfig(floorplan_fraction=0.0, random_colour_prob=0.0),
        ),
    )
    checks = check_scenarios(reader, sorted(PAPER.glob("e*.yaml")))
    return {
        "score_threshold": reader.decode.score_threshold,
        "held_out_mixed": mixed.to_dict(),
        "held_out_palette_arenas": arenas.to_dict(),
        "paper_scenarios": [dataclasses.asdict(c) for c in checks],
        "paper_scenarios_all_ok": all(c.classes_ok for c in checks),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "runs" / "detector")
    parser.add_argument("--steps", type=int, default=DetectorTrainConfig.steps)
    parser.add_argument("--batch-size", type=int, default=DetectorTrainConfig.batch_size)
    parser.add_argument("--seed", type=int, default=DetectorTrainConfig.seed)
    parser.add_argument("--learning-rate", type=float, default=DetectorTrainConfig.learning_rate)
    parser.add_argument(
        "--max-wall-s", type=float, default=None, help="stop (resumable) after this many seconds"
    )
    parser.add_argument(
        "--no-early-stop", action="store_true", help="train the whole schedule even when the targets are met"
    )
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    parser.add_argument(
        "--eval-images", type=int, default=1000, help="held-out images of the final evaluation"
    )
    parser.add_argument("--install", action="store_true", help=f"copy the result to {DETECTOR_CHECKPOINT}")
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--photoreal-dir", default=None, help="photoreal split whose frames join the renders")
    parser.add_argument("--photoreal-fraction", type=float, default=0.5, help="share of photoreal frames")
    parser.add_argument(
        "--photoreal-eval-dir", default=None, help="held-out photoreal split (photoreal_eval.csv)"
    )
    parser.add_argument("--photoreal-eval-images", type=int, default=200)
    parser.add_argument(
        "--init-from", default=None, help="checkpoint whose matching tensors start the network"
    )
    parser.add_argument("--eval-every-steps", type=int, default=DetectorTrainConfig.eval_every_steps)
    parser.add_argument(
        "--checkpoint-every-steps", type=int, default=DetectorTrainConfig.checkpoint_every_steps
    )
    parser.add_argument(
        "--class-loss-weight",
        action="append",
        default=[],
        metavar="CLASS=WEIGHT",
        help="scale one class's heatmap loss (repeatable), e.g. human=2",
    )
    args = parser.parse_args(argv)
    try:
        class_loss_weights = tuple(
            (name, float(weight)) for name, weight in (item.split("=", 1) for item in args.class_loss_weight)
        )
    except ValueError:
        parser.error(f"--class-loss-weight: expected CLASS=WEIGHT, got {args.class_loss_weight}")
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    if args.threads:
        torch.set_num_threads(args.threads)
    config = DetectorTrainConfig(
        steps=args.steps,
        batch_size=args.batch_size,
        learning_rate=args.learning_rate,
        seed=args.seed,
        max_wall_s=args.max_wall_s,
        stop_f1=None if args.no_early_stop else DetectorTrainConfig.stop_f1,
        progress=not args.no_progress,
        photoreal_dir=args.photoreal_dir,
        photoreal_fraction=args.photoreal_fraction if args.photoreal_dir else 0.0,
        photoreal_eval_dir=args.photoreal_eval_dir,
        photoreal_eval_images=args.photoreal_eval_images,
        init_from=args.init_from,
        eval_every_steps=args.eval_every_steps,
        checkpoint_every_steps=args.checkpoint_every_steps,
        class_loss_weights=class_loss_weights,
    )
    model_config = DetectorConfig(class_names=PHOTOREAL_CLASSES) if args.photoreal_dir else None
    command = "python scripts/train_detector.py " + " ".join(argv if argv is not None else sys.argv[1:])
    result = train_detector(args.out, config, model_config, extra={"command": command})
    if result.global_step < config.steps and not result.stopped_early:
        logging.info(
            "stopped by the wall-time limit at step %d; repeat the command to continue", result.global_step
        )
        return 0
    reader = EmbeddedReader.from_pretrained(result.final_dir)
    threshold, validation_f1 = _pick_threshold(reader, config, args.eval_images // 2)
    decode = dataclasses.replace(config.decode, score_threshold=threshold)
    logging.info("validation F1 by score threshold: %s; using %.2f", validation_f1, threshold)
    report = _evaluate(EmbeddedReader(reader.model, decode), args.eval_images)
    report["validation_f1_by_threshold"] = validation_f1
    (args.out / "evaluation.json").write_text(json.dumps(report, indent=2) + "\n")
    mixed, arenas = report["held_out_mixed"], report["held_out_palette_arenas"]
    logging.info(
        "test renders (mixed): F1 %.4f, mean error %.4f m; palette arenas: F1 %.4f, mean error %.4f m; "
        "paper scenarios all right: %s",
        mixed["f1"],
        mixed["mean_position_error_m"],
        arenas["f1"],
        arenas["mean_position_error_m"],
        report["paper_scenarios_all_ok"],
    )
    if args.install:
        meta = read_checkpoint_config(result.final_dir)
        summary = {
            k: {m: report[k][m] for m in ("num_images", "f1", "per_class_f1", "mean_position_error_m")}
            for k in ("held_out_mixed", "held_out_palette_arenas")
        }
        extra = dict(
            meta["extra"],
            evaluation=summary,
            paper_scenarios_all_ok=report["paper_scenarios_all_ok"],
            validation_f1_by_threshold=validation_f1,
        )
        shutil.rmtree(DETECTOR_CHECKPOINT, ignore_errors=True)
        reader.model.save_pretrained(DETECTOR_CHECKPOINT, decode=decode, extra=extra)
        logging.info("installed %s", DETECTOR_CHECKPOINT)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
