"""Colours per obstacle class. Several per class, so a model trained on renders is not tuned to one colour."""

from __future__ import annotations

import numpy as np

CLASS_COLOURS_RGB: dict[str, tuple[tuple[int, int, int], ...]] = {
    "cylinder": ((200, 60, 50), (50, 90, 200), (230, 160, 40), (80, 150, 70), (140, 80, 170), (40, 40, 45)),
    "chair": ((120, 80, 50), (60, 60, 65), (170, 40, 60), (40, 110, 140), (150, 120, 60)),
    "trolley": ((150, 150, 160), (90, 120, 150), (200, 120, 40), (110, 110, 115)),
    "gate": ((240, 200, 40), (230, 100, 30), (60, 160, 200), (200, 50, 50)),
    "human": ((40, 60, 140), (150, 30, 40), (40, 120, 60), (90, 90, 90), (200, 120, 30)),
    "wall": ((75, 75, 80), (110, 100, 90), (95, 85, 110)),
    "unknown": ((35, 35, 40), (60, 50, 45)),
}
SKIN_RGB: tuple[tuple[int, int, int], ...] = ((224, 172, 140), (170, 120, 90), (120, 80, 55), (240, 200, 170))
FLOOR_RGB: tuple[tuple[int, int, int], ...] = (
    (232, 232, 228),
    (238, 230, 214),
    (222, 226, 232),
    (240, 240, 240),
)


def pick(
    rng: np.random.Generator | None, options: tuple[tuple[int, int, int], ...], index: int = 0
) -> np.ndarray:
    """One colour (3,) float in [0, 255]: random with ``rng``, else ``options[index % len]``."""
    if rng is None:
        return np.asarray(options[index % len(options)], dtype=float)
    return np.asarray(options[int(rng.integers(len(options)))], dtype=float)
