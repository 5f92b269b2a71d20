"""Exponential moving average of the weights, saved and resumed with the training state (safetensors only).

``shadow <- d * shadow + (1 - d) * weights`` after every optimizer step, with the warmed-up decay
``d = min(decay, (1 + n) / (10 + n))`` for the ``n``-th update (as diffusers' ``EMAModel`` with
``use_ema_warmup=False``), so the average is not dominated by the random initial weights.
"""

from __future__ import annotations

import copy
from pathlib import Path

import torch
from safetensors.torch import load_file

from impedance_diffusion.checkpoint_io import write_safetensors
from impedance_diffusion.errors import CheckpointError

EMA_FILE = "ema.safetensors"


def ema_decay_at(decay: float, updates: int) -> float:
    """The decay of update number ``updates`` (0-based): ``min(decay, (1 + n) / (10 + n))``."""
    return min(decay, (1.0 + updates) / (10.0 + updates))


class WeightEMA:
    """The EMA of a model's parameters, held in a copy of the model (so it can be evaluated and saved).

    Args:
        model: the model being trained (copied; the copy is the average).
        decay: the target decay, in (0, 1).
        updates: updates already done (when resuming).
    """

    def __init__(self, model: torch.nn.Module, decay: float, updates: int = 0) -> None:
        self.decay = float(decay)
        self.updates = int(updates)
        self.model = copy.deepcopy(model).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)

    @torch.no_grad()
    def update(self, model: torch.nn.Module) -> None:
        """One EMA step towards ``model``'s current parameters."""
        d = ema_decay_at(self.decay, self.updates)
        shadow = list(self.model.parameters())
        current = [p.detach().to(s.device, s.dtype) for s, p in zip(shadow, model.parameters(), strict=True)]
        torch._foreach_lerp_(shadow, current, 1.0 - d)
        self.updates += 1

    def save(self, folder: Path) -> None:
        """Write the averaged weights to ``folder/ema.safetensors`` (atomically)."""
        state = {k: v.detach().cpu().contiguous() for k, v in self.model.state_dict().items()}
        write_safetensors(folder / EMA_FILE, state)

    def load(self, folder: Path) -> None:
        """Read the averaged weights from ``folder/ema.safetensors``.

        Raises:
            CheckpointError: missing or unreadable file, or weights that do not match the model.
        """
        try:
            tensors = load_file(str(folder / EMA_FILE))
        except (OSError, ValueError) as exc:
            raise CheckpointError(f"{folder}: unreadable {EMA_FILE} ({exc})") from exc
        try:
            self.model.load_state_dict(tensors, strict=True)
        except RuntimeError as exc:
            raise CheckpointError(f"{folder / EMA_FILE}: weights do not match the model ({exc})") from None
