"""Shared test settings: offline model loading, repository paths, small scenarios."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

REPO = Path(__file__).resolve().parents[1]
PAPER_SCENARIOS = REPO / "scenarios" / "paper"


@pytest.fixture
def repo() -> Path:
    return REPO


def _find_benchmarks_dir() -> Path | None:
    """The benchmark data for tests: ``$IMPDIFF_BENCHMARKS_DIR``, else ``<repo>/../shared/benchmarks``."""
    env = os.environ.get("IMPDIFF_BENCHMARKS_DIR")
    candidate = Path(env) if env else REPO.parent / "shared" / "benchmarks"
    return candidate.resolve() if candidate.is_dir() else None


#: MovingAI / TransPath data folder, or None when absent (tests needing it skip).
BENCHMARKS_DIR = _find_benchmarks_dir()


@pytest.fixture
def benchmarks_dir() -> Path:
    """The benchmark data folder; skips the test when it is absent."""
    if BENCHMARKS_DIR is None:
        pytest.skip("benchmark data not found: set IMPDIFF_BENCHMARKS_DIR or place it at <repo>/../shared/benchmarks")
    return BENCHMARKS_DIR
