"""Shared test settings: offline model loading, repository paths, the tiny model, one torch thread."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from impedance_diffusion.planning.diffusion.config import DiffusionModelConfig

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

REPO = Path(__file__).resolve().parents[1]
PAPER_SCENARIOS = REPO / "scenarios" / "paper"


@pytest.fixture
def repo() -> Path:
    return REPO


#: The smallest diffusion UNet the tests build, train and sample with: 16 x 16 px, two levels (8, 16 channels).
TINY_MODEL_CONFIG = DiffusionModelConfig(sample_size=16, block_out_channels=(8, 16), norm_num_groups=4)


@pytest.fixture(scope="module")
def one_thread():
    """Torch on one thread for the whole test module (restored afterwards): reproducible, fair on shared CPUs."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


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
        pytest.skip(
            "benchmark data not found: set IMPDIFF_BENCHMARKS_DIR or place it at <repo>/../shared/benchmarks"
        )
    return BENCHMARKS_DIR
