"""The setpoint stream as it is (or, in a dry run, would be) sent: ``setpoints.csv``.

One row per drone per control step: ``t_s`` (backend clock), ``drone`` (0 = leader), ``x_m, y_m, z_m`` in the
world frame (what the radio carries) and ``yaw_rad``.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from impedance_diffusion.atomic_io import write_text_atomic

HEADER = "t_s,drone,x_m,y_m,z_m,yaw_rad"


class SetpointLog:
    """Collects setpoint batches in memory; :meth:`write` stores them as CSV (atomically)."""

    def __init__(self) -> None:
        self._rows: list[np.ndarray] = []

    def add(self, t_s: float, world_m: np.ndarray, yaw_rad: float) -> None:
        """Record the (N, 3) world-frame batch sent at ``t_s``."""
        world = np.asarray(world_m, float)
        n = world.shape[0]
        block = np.column_stack([np.full(n, t_s), np.arange(n), world, np.full(n, yaw_rad)])
        self._rows.append(block)

    @property
    def num_batches(self) -> int:
        return len(self._rows)

    def table(self) -> np.ndarray:
        """(rows, 6) array in CSV column order."""
        return np.vstack(self._rows) if self._rows else np.zeros((0, 6))

    def csv_text(self) -> str:
        buffer = io.StringIO()
        buffer.write(HEADER + "\n")
        for t_s, drone, x, y, z, yaw in self.table():
            buffer.write(f"{t_s:.6f},{int(drone)},{x:.6f},{y:.6f},{z:.6f},{yaw:.6f}\n")
        return buffer.getvalue()

    def write(self, path: str | Path) -> Path:
        path = Path(path)
        write_text_atomic(path, self.csv_text())
        return path


def read_setpoints_csv(path: str | Path) -> np.ndarray:
    """(rows, 6) array of a ``setpoints.csv`` (t_s, drone, x_m, y_m, z_m, yaw_rad)."""
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
