"""Dataset generation: deterministic, parallel over shards, resumable after a kill.

Shard ``i`` of a split is generated from ``SeedSequence([seed, split_code, i])`` alone, so the same seed gives
byte-identical shards whatever the number of workers, and a rerun after SIGKILL regenerates exactly the shards
that were not complete or whose stored checksums no longer match.

A split folder records what it was generated from (:mod:`impedance_diffusion.data.manifest`): a run resumes only
into a folder of the same seed, generator version, sizes and sample configuration, and refuses otherwise;
``overwrite=True`` deletes the split (moved aside atomically first) and starts again.
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from impedance_diffusion.atomic_io import write_json_atomic
from impedance_diffusion.data.fpv_sample import FPV_GENERATOR_VERSION, FPVSampleConfig, make_fpv_sample
from impedance_diffusion.data.manifest import (
    GENERATION_FILE,
    MANIFEST_FILE,
    check_same_identity,
    file_sha256,
    generation_id,
    load_generation_record,
)
from impedance_diffusion.data.sample import GENERATOR_VERSION, TopviewSampleConfig, make_topview_sample
from impedance_diffusion.data.shards import SHARD_META, read_scenes, shard_name, shard_problem, write_shard
from impedance_diffusion.data.workers import orphan_safe_pool
from impedance_diffusion.errors import InputError
from impedance_diffusion.validation import check_choice, check_int

logger = logging.getLogger(__name__)

#: The paper's split sizes for Diffusion Planner 1.
DEFAULT_SPLIT_SIZES: dict[str, int] = {"train": 10_000, "val": 1_500, "test": 1_647}
#: Split sizes per sample kind (Diffusion Planner 2's FPV set: 10,000 / 1,500 / 1,500).
SPLIT_SIZES_BY_KIND: dict[str, dict[str, int]] = {
    "topview": DEFAULT_SPLIT_SIZES,
    "fpv": {"train": 10_000, "val": 1_500, "test": 1_500},
}
#: Per sample kind: its generator version and its sample function ``(rng, sample_config) -> sample``.
SAMPLE_KINDS = {
    "topview": (GENERATOR_VERSION, make_topview_sample),
    "fpv": (FPV_GENERATOR_VERSION, make_fpv_sample),
}
_SPLIT_CODES = {"train": 0, "val": 1, "test": 2}
_SPLIT_ENTRY = re.compile(r"(manifest\.json|generation\.json|shard_\d{5}|shard_\d{5}\.tmp-\d+|\..*\.tmp)")


MAX_SAMPLES_PER_SPLIT = 10_000_000
MAX_SHARD_SIZE = 100_000
MAX_WORKERS = 64


@dataclass(frozen=True)
class GenerateConfig:
    """One split's generation settings."""

    split: str
    num_samples: int
    seed: int = 0
    shard_size: int = 250
    workers: int = 1
    sample: TopviewSampleConfig | FPVSampleConfig = TopviewSampleConfig()

    @property
    def kind(self) -> str:
        """The sample kind, from the sample configuration's type: ``topview`` or ``fpv``."""
        return "fpv" if isinstance(self.sample, FPVSampleConfig) else "topview"

    def __post_init__(self) -> None:
        check_choice("generate", "split", self.split, tuple(_SPLIT_CODES))
        check_int("generate", "n", self.num_samples, 1, MAX_SAMPLES_PER_SPLIT)
        check_int("generate", "shard_size", self.shard_size, 1, MAX_SHARD_SIZE)
        check_int("generate", "workers", self.workers, 1, MAX_WORKERS)
        check_int("generate", "seed", self.seed, 0)

    @property
    def num_shards(self) -> int:
        return math.ceil(self.num_samples / self.shard_size)

    def shard_count(self, index: int) -> int:
        return min(self.shard_size, self.num_samples - index * self.shard_size)


def generation_identity(config: GenerateConfig) -> dict:
    """What a split generated with ``config`` is made from (the fields a resumed run must share)."""
    identity = {
        "kind": config.kind,
        "generator_version": SAMPLE_KINDS[config.kind][0],
        "split": config.split,
        "seed": config.seed,
        "num_samples": config.num_samples,
        "shard_size": config.shard_size,
        "sample_config": asdict(config.sample),
    }
    return json.loads(json.dumps(identity))  # tuples -> lists, as read back


def check_resumable(out_dir: str | Path, config: GenerateConfig) -> None:
    """Refuse to continue ``out_dir/<split>`` with ``config`` unless it was generated with the same identity.

    Raises:
        ConfigError: a different seed, generator version, size, shard size or sample setting (one line naming
            the field and both values).
        InputError: a damaged generation record or manifest, or shards with no record of their origin.
    """
    split_dir = Path(out_dir) / config.split
    if not split_dir.exists():
        return
    if not split_dir.is_dir():
        raise InputError(f"{split_dir}: exists and is not a folder")
    try:
        saved = load_generation_record(split_dir)
    except InputError as exc:
        raise InputError(f"{exc}; use --overwrite to start the split again") from None
    if saved is None:
        if _shard_dirs(split_dir):
            raise InputError(
                f"{split_dir}: holds shards but no {GENERATION_FILE} or {MANIFEST_FILE}, so their seed and "
                "settings are unknown (use --overwrite to start the split again)"
            )
        return
    check_same_identity(split_dir, saved, generation_identity(config))


def wipe_split(split_dir: Path) -> None:
    """Delete a split folder: first moved aside in one rename, so it is never left half deleted.

    Raises:
        InputError: the folder holds anything a generation does not write (it is left alone).
    """
    if not split_dir.exists():
        return
    if not split_dir.is_dir():
        raise InputError(f"{split_dir}: exists and is not a folder; not deleting it")
    strangers = sorted(p.name for p in split_dir.iterdir() if not _SPLIT_ENTRY.fullmatch(p.name))
    if strangers:
        raise InputError(f"{split_dir}: not a generated split (holds {strangers[:3]}); not deleting it")
    trash = split_dir.with_name(f".{split_dir.name}.wipe-{os.getpid()}")
    shutil.rmtree(trash, ignore_errors=True)
    os.replace(split_dir, trash)
    shutil.rmtree(trash)
    logger.info("%s: deleted (--overwrite)", split_dir)


def _shard_dirs(split_dir: Path) -> list[Path]:
    return sorted(p for p in split_dir.glob("shard_*") if re.fullmatch(r"shard_\d{5}", p.name))


def _generate_shard(args: tuple[Path, GenerateConfig, int, str]) -> int:
    split_dir, config, index, generation = args
    seeds = np.random.SeedSequence([config.seed, _SPLIT_CODES[config.split], index]).spawn(
        config.shard_count(index)
    )
    make_sample = SAMPLE_KINDS[config.kind][1]
    samples = [make_sample(np.random.default_rng(s), config.sample) for s in seeds]
    write_shard(split_dir, index, samples, generation)
    return index


def generate_split(
    out_dir: str | Path, config: GenerateConfig, progress: bool = True, overwrite: bool = False
) -> dict:
    """Generate (or complete) one split under ``out_dir/<split>``; returns the manifest.

    Args:
        out_dir: the data folder.
        config: the split's settings.
        progress: show a progress bar.
        overwrite: delete the split first and generate it from scratch.

    Raises:
        ConfigError: the folder was generated with another identity (see :func:`check_resumable`).
        InputError: a damaged generation record, or (with ``overwrite``) a folder that is not a split.
    """
    split_dir = Path(out_dir) / config.split
    for stale in split_dir.parent.glob(f".{config.split}.wipe-*"):
        shutil.rmtree(stale, ignore_errors=True)
    if overwrite:
        wipe_split(split_dir)
    else:
        check_resumable(out_dir, config)
    identity = generation_identity(config)
    generation = generation_id(identity)
    split_dir.mkdir(parents=True, exist_ok=True)
    if not (split_dir / GENERATION_FILE).is_file():
        write_json_atomic(split_dir / GENERATION_FILE, {**identity, "generation_id": generation})
    for stale in split_dir.glob("shard_*.tmp-*"):
        shutil.rmtree(stale, ignore_errors=True)
    todo = []
    for i in range(config.num_shards):
        shard_dir = split_dir / shard_name(i)
        problem = shard_problem(shard_dir, config.shard_count(i), generation, verify=True)
        if problem is None:
            continue
        if problem != "missing":
            logger.warning("%s: %s; regenerating it", shard_dir, problem)
        todo.append(i)
    if todo:
        (split_dir / MANIFEST_FILE).unlink(missing_ok=True)  # incomplete until the last shard is back
    for i in todo:
        shutil.rmtree(split_dir / shard_name(i), ignore_errors=True)
    logger.info("%s: %d of %d shards to generate", split_dir, len(todo), config.num_shards)
    start = time.perf_counter()
    bar = tqdm(total=len(todo), desc=f"{config.split} shards", disable=not progress, unit="shard")
    args = [(split_dir, config, i, generation) for i in todo]
    if config.workers == 1 or len(args) <= 1:
        for a in args:
            _generate_shard(a)
            bar.update()
    else:
        with orphan_safe_pool(min(config.workers, len(args))) as pool:
            for _ in pool.map(_generate_shard, args):
                bar.update()
    bar.close()
    elapsed = time.perf_counter() - start
    manifest = {
        **identity,
        "generation_id": generation,
        "num_shards": config.num_shards,
        "resolution_px": config.sample.resolution_px,
        "scene_mix": _scene_mix(split_dir, config),
        "shard_sha256": [
            file_sha256(split_dir / shard_name(i) / SHARD_META) for i in range(config.num_shards)
        ],
    }
    write_json_atomic(split_dir / MANIFEST_FILE, manifest)
    if todo:
        logger.info("%s: generated %d shards in %.1f s", split_dir, len(todo), elapsed)
    return manifest


def _scene_mix(split_dir: Path, config: GenerateConfig) -> dict[str, int]:
    mix: dict[str, int] = {}
    for i in range(config.num_shards):
        for entry in read_scenes(split_dir / shard_name(i), config.shard_count(i)):
            mix[entry["scene_kind"]] = mix.get(entry["scene_kind"], 0) + 1
    return dict(sorted(mix.items()))
