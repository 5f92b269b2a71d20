"""Write the FPV checkpoint to ship from a training run folder: its last weights replaced by their EMA.

Usage: ``python scripts/ship_fpv_checkpoint.py RUN_DIR DEST_DIR`` (e.g. ``~/.cache/impdiff/runs/fpv``
``src/impedance_diffusion/checkpoints/fpv``). The provenance written into ``config.json`` names the data and
training commands; edit ``DATE`` and ``HARDWARE`` when the run is taken elsewhere. ``DEST_DIR`` is replaced
whole (written beside it first, then renamed).
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

from safetensors.torch import load_file

from impedance_diffusion.planning.diffusion.config import SamplerConfig
from impedance_diffusion.planning.diffusion.model import TopViewDiffusionModel, read_checkpoint_config

DATA_COMMAND = (
    "impdiff data generate --kind fpv --split all --out ~/.cache/impdiff/data/fpv --seed 0 --workers 2"
)
TRAIN_COMMAND = (
    "OMP_NUM_THREADS=1 impdiff train --data ~/.cache/impdiff/data/fpv --out ~/.cache/impdiff/runs/fpv "
    "--epochs 30 --checkpoint-every 100 --ema-decay 0.999"
)
DATE = "2026-12-16"
HARDWARE = "2-core CPU, 1 torch thread, no GPU, shared with other jobs"
STEPS_PLANNED = 9360


def main(run: Path, dest: Path) -> dict:
    """Write ``dest`` from ``run/last`` (model folder + ``ema.safetensors``); return the provenance."""
    last = run / "last"
    meta = read_checkpoint_config(last / "model")
    model = TopViewDiffusionModel.from_pretrained(last / "model")
    model.load_state_dict(load_file(str(last / "ema.safetensors")), strict=True)
    val_rows = (run / "val.csv").read_text().strip().splitlines()[1:]
    last_val = val_rows[-1].split(",") if val_rows else None
    step = int(meta["extra"].get("global_step", 0))
    extra = {
        "global_step": step,
        "epochs_completed": int(last_val[0]) + 1 if last_val else 0,
        "val_loss": float(last_val[2]) if last_val else None,
        "dataset_kind": "fpv",
        "weights": "EMA of the weights (training/ema.py), decay 0.999 with warm-up",
        "training": {
            "data_command": DATA_COMMAND,
            "data_seed": 0,
            "train_samples": 10000,
            "val_samples": 1500,
            "train_command": TRAIN_COMMAND,
            "optimizer_steps": step,
            "steps_planned": STEPS_PLANNED,
            "batch_size": 32,
            "status": "partial: taken from a run still in progress (resumable from its run folder)",
            "hardware": HARDWARE,
            "date": DATE,
        },
    }
    tmp = dest.with_name(dest.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    model.save_pretrained(tmp, sampler=SamplerConfig(**meta["sampler"]), extra=extra)
    shutil.rmtree(dest, ignore_errors=True)
    tmp.rename(dest)
    return extra


if __name__ == "__main__":
    print(json.dumps(main(Path(sys.argv[1]).expanduser(), Path(sys.argv[2]).expanduser()), indent=2))
