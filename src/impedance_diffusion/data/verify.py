"""Check a generated data folder end to end: manifests, every shard's files, checksums, shapes and counts."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from impedance_diffusion.data.manifest import (
    GENERATION_FILE,
    MANIFEST_FILE,
    file_sha256,
    generation_id,
    load_manifest,
    read_json_object,
)
from impedance_diffusion.data.shards import SHARD_META, open_shard, read_scenes, shard_name, shard_problem
from impedance_diffusion.errors import InputError

SPLIT_NAMES = ("train", "val", "test")


@dataclass(frozen=True)
class SplitReport:
    """The verdict on one split folder.

    Attributes:
        split_dir: the split folder.
        samples: samples in the shards that passed every check.
        shards: shards that passed every check.
        problems: one line per problem, each naming the file or shard folder.
    """

    split_dir: Path
    samples: int
    shards: int
    problems: tuple[str, ...]

    @property
    def ok(self) -> bool:
        return not self.problems


@dataclass(frozen=True)
class VerifyReport:
    """The verdict on a data folder: one :class:`SplitReport` per split found."""

    root: Path
    splits: tuple[SplitReport, ...]

    @property
    def ok(self) -> bool:
        return all(s.ok for s in self.splits)

    @property
    def problems(self) -> tuple[str, ...]:
        return tuple(p for s in self.splits for p in s.problems)

    def summary(self) -> str:
        """One line: ``DIR: OK (...)`` or ``DIR: N problems (...)``."""
        parts = ", ".join(f"{s.split_dir.name} {s.samples}" for s in self.splits)
        samples, shards = sum(s.samples for s in self.splits), sum(s.shards for s in self.splits)
        if self.ok:
            return f"{self.root}: OK ({parts}; {samples} samples in {shards} shards, checksums match)"
        bad = len(self.problems)
        return f"{self.root}: {bad} problem{'s' if bad != 1 else ''} ({parts} samples verified)"

    def to_dict(self) -> dict:
        return {
            "root": str(self.root),
            "ok": self.ok,
            "splits": [
                {
                    "split_dir": str(s.split_dir),
                    "ok": s.ok,
                    "samples": s.samples,
                    "shards": s.shards,
                    "problems": list(s.problems),
                }
                for s in self.splits
            ],
        }


def _is_split_dir(path: Path) -> bool:
    if not path.is_dir():
        return False
    if (path / MANIFEST_FILE).exists() or (path / GENERATION_FILE).exists():
        return True
    return any(re.fullmatch(r"shard_\d{5}", p.name) for p in path.glob("shard_*"))


def find_splits(root: str | Path) -> list[Path]:
    """The split folders of a data folder (or ``[root]`` when ``root`` is itself a split folder).

    Raises:
        InputError: ``root`` is not a data folder.
    """
    root = Path(root)
    if not root.is_dir():
        raise InputError(f"{root}: not a data folder (no such folder)")
    if _is_split_dir(root):
        return [root]
    splits = [root / name for name in SPLIT_NAMES if _is_split_dir(root / name)]
    if not splits:
        raise InputError(
            f"{root}: not a data folder (no {MANIFEST_FILE} or {'/'.join(SPLIT_NAMES)} split folders)"
        )
    return splits


def _prefixed(where: Path, message: str) -> str:
    return message if message.startswith(str(where)) else f"{where}: {message}"


def verify_split(split_dir: Path) -> SplitReport:
    """Check one split folder: manifest, generation record, and every shard's files, checksums and shapes."""
    try:
        manifest = load_manifest(split_dir)
    except InputError as exc:
        return SplitReport(split_dir, 0, 0, (str(exc),))
    problems: list[str] = []
    recorded = manifest.get("generation_id")
    if recorded is not None and recorded != generation_id(manifest):
        problems.append(f"{split_dir / MANIFEST_FILE}: generation_id does not match the manifest's fields")
    if (split_dir / GENERATION_FILE).is_file():
        try:
            record = read_json_object(split_dir / GENERATION_FILE, "generation record")
            if recorded is not None and record.get("generation_id") != recorded:
                problems.append(f"{split_dir / GENERATION_FILE}: another generation than the manifest's")
        except InputError as exc:
            problems.append(str(exc))
    hashes = manifest.get("shard_sha256")
    n, size = manifest["num_samples"], manifest["shard_size"]
    samples = shards = 0
    for i in range(manifest["num_shards"]):
        shard_dir = split_dir / shard_name(i)
        expected = min(size, n - i * size)
        problem = shard_problem(shard_dir, expected, recorded, verify=True)
        if problem is None and hashes is not None and file_sha256(shard_dir / SHARD_META) != hashes[i]:
            problem = f"{SHARD_META} does not match the manifest's checksum"
        if problem is None:
            try:
                count, _ = open_shard(shard_dir, manifest["resolution_px"])
                read_scenes(shard_dir, count)
            except InputError as exc:
                problem = str(exc)
        if problem is None:
            samples, shards = samples + expected, shards + 1
        else:
            problems.append(_prefixed(shard_dir, problem))
    for extra in sorted(split_dir.glob("shard_*")):
        m = re.fullmatch(r"shard_(\d{5})", extra.name)
        if m and int(m.group(1)) >= manifest["num_shards"]:
            problems.append(f"{extra}: not listed in the manifest ({manifest['num_shards']} shards)")
    return SplitReport(split_dir, samples, shards, tuple(problems))


def verify_data_folder(root: str | Path) -> VerifyReport:
    """Check every split of a data folder (or one split folder).

    Raises:
        InputError: ``root`` is not a data folder.
    """
    return VerifyReport(Path(root), tuple(verify_split(s) for s in find_splits(root)))
