"""Resumable training state without pickles: optimizer tensors in safetensors, everything else in JSON.

Both files are written atomically with the user's umask (see :mod:`impedance_diffusion.atomic_io`).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import torch
from safetensors.torch import load_file

from impedance_diffusion.atomic_io import write_text_atomic
from impedance_diffusion.checkpoint_io import write_safetensors
from impedance_diffusion.errors import CheckpointError

OPTIMIZER_FILE = "optimizer.safetensors"
STATE_FILE = "training_state.json"


def save_training_state(folder: Path, optimizer: torch.optim.Optimizer, state: dict) -> None:
    """Write the optimizer's tensors and ``state`` (JSON-serialisable, plus the param groups) into ``folder``."""
    opt = optimizer.state_dict()
    tensors = {f"{idx}.{name}": value for idx, entry in opt["state"].items() for name, value in entry.items()}
    write_safetensors(folder / OPTIMIZER_FILE, tensors)
    state = dict(state, optimizer_param_groups=opt["param_groups"])
    write_text_atomic(folder / STATE_FILE, json.dumps(state, indent=2) + "\n")


def load_training_state(
    folder: Path,
    optimizer: torch.optim.Optimizer,
    state_type: str,
    state_version: int,
    check: Callable[[dict], None] | None = None,
) -> dict:
    """Read ``folder``'s training state, ``check`` it, then restore the optimizer; returns the state.

    Raises:
        CheckpointError: unreadable files, or a state of another type or version.
    """
    try:
        state = json.loads((folder / STATE_FILE).read_text())
        tensors = load_file(str(folder / OPTIMIZER_FILE))
    except (OSError, ValueError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{folder}: unreadable training state ({exc})") from exc
    if state.get("type") != state_type or state.get("format_version") != state_version:
        raise CheckpointError(f"{folder}: not a {state_type} v{state_version} checkpoint")
    if check is not None:
        check(state)
    opt_state: dict[int, dict[str, torch.Tensor]] = {}
    for key, value in tensors.items():
        idx, name = key.split(".", 1)
        opt_state.setdefault(int(idx), {})[name] = value
    groups = state["optimizer_param_groups"]
    for g in groups:
        g["betas"] = tuple(g["betas"])
    optimizer.load_state_dict({"state": opt_state, "param_groups": groups})
    return state
