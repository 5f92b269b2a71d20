"""`impdiff train`: train (or resume) the top-view diffusion planner on a generated data set.

Exit codes: 0 trained; 1 training diverged (a non-finite loss or weights; nothing non-finite is saved);
2 bad input (including a resume with other settings, model or data than ``OUT/last``: use ``--overwrite``).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from impedance_diffusion.atomic_io import prepare_output_dir
from impedance_diffusion.cli.common import add_json_flag, emit_result
from impedance_diffusion.errors import ConfigError, short_repr


def register(sub: argparse._SubParsersAction) -> None:
    """Register `train`."""
    train = sub.add_parser("train", help="train the top-view diffusion planner (resumes from OUT/last)")
    train.add_argument("--data", required=True, help="data folder with train/ and val/ splits")
    train.add_argument("--out", required=True, help="run folder (checkpoints, metrics.csv, val.csv)")
    train.add_argument("--epochs", type=int, default=30, help="epochs over the training split")
    train.add_argument("--batch-size", type=int, default=32, help="samples per optimizer step")
    train.add_argument("--lr", type=float, default=5e-4, help="learning rate")
    train.add_argument("--seed", type=int, default=0, help="seed of initialisation, shuffling and noise")
    train.add_argument(
        "--max-steps", type=int, default=None, help="stop after this many optimizer steps (default: no limit)"
    )
    train.add_argument(
        "--limit", type=int, default=None, help="use only the first N training samples (default: all)"
    )
    train.add_argument("--val-limit", type=int, default=512, help="validation samples per epoch")
    train.add_argument("--channels", default="16,32,64,128", help="UNet block widths, comma separated")
    train.add_argument(
        "--checkpoint-every", type=int, default=250, help="optimizer steps between checkpoints"
    )
    train.add_argument("--no-progress", action="store_true", help="no progress bar")
    train.add_argument(
        "--ema-decay",
        type=float,
        default=None,
        help="keep an EMA of the weights with this decay (e.g. 0.999, warmed up); the final checkpoint holds it",
    )
    train.add_argument(
        "--init-from",
        default=None,
        help="start a new run from this checkpoint folder's weights (fine-tuning; --channels then come from "
        "it) instead of a random initialisation (default: random)",
    )
    train.add_argument(
        "--overwrite", action="store_true", help="delete OUT's checkpoints and logs and start again"
    )
    add_json_flag(train)
    train.set_defaults(handler=cmd_train)


def cmd_train(args: argparse.Namespace) -> int:
    from impedance_diffusion.data.torch_dataset import TopviewTorchDataset
    from impedance_diffusion.planning.diffusion.config import DiffusionModelConfig
    from impedance_diffusion.training.config import TrainRunConfig
    from impedance_diffusion.training.loop import TrainingDivergedError, train

    try:
        channels = tuple(int(c) for c in args.channels.split(","))
    except ValueError:
        raise ConfigError(
            f"--channels = {short_repr(args.channels)}: expected comma-separated integers"
        ) from None
    prepare_output_dir(args.out, "--out folder")  # before the data is opened and the model built
    model_config = DiffusionModelConfig(block_out_channels=channels)
    if args.init_from is not None:  # the checkpoint's architecture; a bad folder fails here, before the data
        from impedance_diffusion.planning.diffusion.model import TopViewDiffusionModel

        model_config = TopViewDiffusionModel.from_pretrained(args.init_from).config
    run = TrainRunConfig(
        epochs=args.epochs,
        batch_size=args.batch_size,
        learning_rate=args.lr,
        seed=args.seed,
        max_steps=args.max_steps,
        checkpoint_every_steps=args.checkpoint_every,
        progress=not args.no_progress,
        ema_decay=args.ema_decay,
        init_from=None if args.init_from is None else str(Path(args.init_from).resolve()),
    )
    train_set = TopviewTorchDataset(args.data, "train", limit=args.limit)
    val_set = TopviewTorchDataset(args.data, "val", limit=args.val_limit)
    if train_set.kind != "topview":  # flips and quarter turns of a first-person view are not views
        run = dataclasses.replace(run, augment_dihedral=False)
    try:
        result = train(run, model_config, train_set, val_set, args.out, overwrite=args.overwrite)
    except TrainingDivergedError as exc:  # the run itself failed: exit 1, not a bad-input 2
        print(f"impdiff: error: {exc}", file=sys.stderr)
        return 1
    summary = {
        "final_dir": str(result.final_dir),
        "global_step": result.global_step,
        "epochs_completed": result.epochs_completed,
        "val_loss": result.val_loss,
        "samples_per_s": result.samples_per_s,
    }
    emit_result(args, summary)
    return 0
