"""The training view of a generated split: a torch ``Dataset`` over memory-mapped shards."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from impedance_diffusion.data.shards import ShardReader
from impedance_diffusion.validation import check_int, check_optional


class TopviewTorchDataset(Dataset):
    """Items ``{"image": (3, R, R) float32 in [-1, 1], "target": (3, R, R) float32 in [0, 1],
    "start_px": (2,) float32, "goal_px": (2,) float32}`` from ``<root>/<split>``.

    Args:
        root: folder holding the split folders (``data/topview``).
        split: ``train``, ``val`` or ``test``.
        limit: use only the first ``limit`` samples (None = all).

    Raises:
        InputError: a missing or damaged split folder (one line naming the file).
    """

    def __init__(self, root: str | Path, split: str, limit: int | None = None) -> None:
        check_optional(check_int, "TopviewTorchDataset", "limit", limit, 0)
        self.reader = ShardReader(Path(root) / split)
        self._length = len(self.reader) if limit is None else min(limit, len(self.reader))

    @property
    def kind(self) -> str:
        """The split's sample kind from its manifest: ``topview`` or ``fpv``."""
        return str(self.reader.manifest["kind"])

    def __len__(self) -> int:
        return self._length

    @property
    def identity(self) -> dict:
        """What this view holds: the split folder's manifest hash and the number of samples used."""
        return {"manifest_sha256": self.reader.manifest_sha256, "samples": self._length}

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        if not 0 <= index < self._length:
            raise IndexError(index)
        item = self.reader[index]
        image = np.asarray(item["images"], dtype=np.float32).transpose(2, 0, 1) / 127.5 - 1.0
        return {
            "image": torch.from_numpy(image),
            "target": torch.from_numpy(np.asarray(item["targets"], dtype=np.float32)),
            "start_px": torch.from_numpy(np.array(item["start_px"], dtype=np.float32)),
            "goal_px": torch.from_numpy(np.array(item["goal_px"], dtype=np.float32)),
        }
