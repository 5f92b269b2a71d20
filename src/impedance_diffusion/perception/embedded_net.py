"""What every small embedded network of perception shares: seeded construction and its checkpoint folder.

A subclass sets :attr:`EmbeddedNet.checkpoint_type`, ``checkpoint_kind``, ``format_version`` and ``config_cls``
(a frozen config with ``to_dict`` / ``from_dict``) and builds itself from one config. Its checkpoint is a
folder with ``config.json`` (type, format version, kind, model config, extra metadata) and
``model.safetensors``; nothing is ever unpickled.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any, ClassVar, Self

import torch
from torch import nn

from impedance_diffusion.checkpoint_io import load_configured_model, read_typed_config, write_checkpoint

logger = logging.getLogger(__name__)


class EmbeddedNet(nn.Module):
    """A network built from one config, saved to and loaded from a typed checkpoint folder."""

    checkpoint_type: ClassVar[str]
    checkpoint_kind: ClassVar[str]
    format_version: ClassVar[int]
    config_cls: ClassVar[type]

    def __init__(self, config: Any) -> None:
        super().__init__()
        self.config = config

    @classmethod
    def from_config(cls, config: Any, seed: int = 0) -> Self:
        """A freshly initialised network whose weights depend only on ``seed`` (global RNG untouched)."""
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            return cls(config)

    def num_parameters(self) -> int:
        """Number of trainable parameters."""
        return sum(p.numel() for p in self.parameters() if p.requires_grad)

    def save_pretrained(self, path: str | os.PathLike, extra: dict[str, Any] | None = None) -> Path:
        """Write ``config.json`` and ``model.safetensors`` into the folder ``path`` (created if needed)."""
        meta = {"kind": self.checkpoint_kind, "model": self.config.to_dict(), "extra": extra or {}}
        return write_checkpoint(path, self, self.checkpoint_type, self.format_version, meta)

    @classmethod
    def from_pretrained(cls, path: str | os.PathLike) -> Self:
        """Load a checkpoint folder written by :meth:`save_pretrained` (CPU, eval mode).

        Raises:
            CheckpointError: missing folder or files, corrupt JSON or weights, wrong type, kind or version,
                weights that do not match the configuration.
        """
        folder = Path(path)
        meta = read_typed_config(folder, cls.checkpoint_type, cls.format_version, (cls.checkpoint_kind,))
        model = load_configured_model(folder, meta, cls.config_cls, cls)
        logger.info("loaded %s (%d parameters) from %s", cls.checkpoint_type, model.num_parameters(), folder)
        return model
