"""FAISS index over the embedded database descriptions, cached on disk and rebuilt when stale.

A saved index is a folder with two files:

* ``index.faiss``: a FAISS ``IndexFlatIP`` over the unit-length embeddings (inner product = cosine);
* ``metadata.json``: format version, embedding model name and dimension, database version and content
  hash, the SHA-256 of ``index.faiss`` and the list of indexed entries (text, kind, name, classes).

:func:`load_or_build_index` loads the folder when its metadata matches the database and the embedder,
and rebuilds (and rewrites) it otherwise. Files are written to a temporary name and moved into place with
``os.replace``, so a reader never sees half a file; the index hash in the metadata catches a folder whose
two files come from different builds.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from impedance_diffusion.atomic_io import make_private_dir, write_bytes_atomic
from impedance_diffusion.errors import ImpedanceDiffusionError
from impedance_diffusion.retrieval.database import ImpedanceDatabase
from impedance_diffusion.retrieval.embedder import TextEmbedder

logger = logging.getLogger(__name__)

INDEX_FORMAT_VERSION = 1
INDEX_FILE = "index.faiss"
METADATA_FILE = "metadata.json"
CACHE_ENV_VAR = "IMPDIFF_CACHE_DIR"
ENTRY_KINDS = ("class", "scenario", "ignore")


@dataclass(frozen=True)
class IndexEntry:
    """One indexed description.

    Attributes:
        text: the description.
        kind: ``"class"``, ``"scenario"`` or ``"ignore"`` (a phrase naming no obstacle).
        name: the class or scenario name (``"ignore"`` for ignore phrases).
        classes: the classes the entry stands for: ``(name,)`` for a class, the scenario's classes,
            ``()`` for ignore phrases.
    """

    text: str
    kind: str
    name: str
    classes: tuple[str, ...]


def database_entries(database: ImpedanceDatabase) -> list[IndexEntry]:
    """Every description of ``database`` as an :class:`IndexEntry`, in a stable order."""
    entries = [IndexEntry(t, "class", c.name, (c.name,)) for c in database.classes for t in c.descriptions]
    entries += [
        IndexEntry(t, "scenario", s.name, s.classes) for s in database.scenarios for t in s.descriptions
    ]
    entries += [IndexEntry(t, "ignore", "ignore", ()) for t in database.ignore]
    return entries


def default_cache_dir() -> Path:
    """The index cache folder: ``$IMPDIFF_CACHE_DIR/rag``, else ``~/.cache/impedance_diffusion/rag``."""
    root = os.environ.get(CACHE_ENV_VAR)
    base = Path(root).expanduser() if root else Path.home() / ".cache" / "impedance_diffusion"
    return base / "rag"


class DescriptionIndex:
    """Cosine-similarity search over the database descriptions.

    Build with :meth:`build`, or get a cached one with :func:`load_or_build_index`.

    Args:
        index: a FAISS index holding one unit vector per entry.
        entries: the entries, in index order.
        metadata: the metadata describing how the index was built (see module docstring).
    """

    def __init__(self, index: Any, entries: list[IndexEntry], metadata: dict[str, Any]) -> None:
        if index.ntotal != len(entries):
            raise ImpedanceDiffusionError(f"index holds {index.ntotal} vectors for {len(entries)} entries")
        self.index = index
        self.entries = tuple(entries)
        self.metadata = metadata

    @property
    def dim(self) -> int:
        """Vector length."""
        return int(self.index.d)

    def __len__(self) -> int:
        return len(self.entries)

    @classmethod
    def build(cls, database: ImpedanceDatabase, embedder: TextEmbedder) -> DescriptionIndex:
        """Embed every description of ``database`` and index it (in memory)."""
        import faiss

        start = time.perf_counter()
        entries = database_entries(database)
        vectors = np.ascontiguousarray(embedder.encode([e.text for e in entries]), dtype=np.float32)
        if vectors.shape != (len(entries), embedder.dim):
            raise ImpedanceDiffusionError(
                f"embedder returned shape {vectors.shape}, expected {(len(entries), embedder.dim)}"
            )
        index = faiss.IndexFlatIP(embedder.dim)
        index.add(vectors)
        metadata = {
            "format_version": INDEX_FORMAT_VERSION,
            "embedding_model": embedder.model_name,
            "embedding_dim": int(embedder.dim),
            "database_version": database.version,
            "database_hash": database.content_hash,
            "entries": [
                {"text": e.text, "kind": e.kind, "name": e.name, "classes": list(e.classes)} for e in entries
            ],
        }
        logger.info(
            "built retrieval index: %d descriptions in %.2f s", len(entries), time.perf_counter() - start
        )
        return cls(index, entries, metadata)

    def search(self, vectors: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The ``k`` nearest entries of each query vector.

        Args:
            vectors: (N, dim) float32 unit vectors.
            k: neighbours per query (clipped to the index size).

        Returns:
            ``(scores, ids)``, both (N, k'): cosine similarities (descending) and entry indices.
        """
        k = max(1, min(int(k), len(self.entries)))
        scores, ids = self.index.search(np.ascontiguousarray(vectors, dtype=np.float32), k)
        return scores, ids

    def matches(self, database: ImpedanceDatabase, embedder: TextEmbedder) -> str | None:
        """Why this index does not fit ``database`` and ``embedder`` (None when it fits)."""
        expected = {
            "format_version": INDEX_FORMAT_VERSION,
            "embedding_model": embedder.model_name,
            "embedding_dim": int(embedder.dim),
            "database_version": database.version,
            "database_hash": database.content_hash,
        }
        for key, value in expected.items():
            if self.metadata.get(key) != value:
                return f"{key} is {self.metadata.get(key)!r}, expected {value!r}"
        return None

    def save(self, directory: str | Path) -> Path:
        """Write ``index.faiss`` and ``metadata.json`` into ``directory`` (atomically, index first).

        A ``directory`` that does not exist yet is created private to the user (0700); the files in it get
        the user's umask.
        """
        import faiss

        directory = make_private_dir(directory)
        data = faiss.serialize_index(self.index).tobytes()
        metadata = {**self.metadata, "index_sha256": hashlib.sha256(data).hexdigest()}
        write_bytes_atomic(directory / INDEX_FILE, data)
        write_bytes_atomic(directory / METADATA_FILE, json.dumps(metadata, indent=1).encode("utf-8"))
        self.metadata = metadata
        logger.info("saved retrieval index to %s", directory)
        return directory

    @classmethod
    def load(cls, directory: str | Path) -> DescriptionIndex:
        """Read a saved index.

        Raises:
            ImpedanceDiffusionError: files missing, unreadable, inconsistent or of another format.
        """
        import faiss

        directory = Path(directory)
        try:
            metadata = json.loads((directory / METADATA_FILE).read_text(encoding="utf-8"))
            data = (directory / INDEX_FILE).read_bytes()
        except (OSError, ValueError) as exc:
            raise ImpedanceDiffusionError(f"{directory}: cannot read the retrieval index: {exc}") from exc
        if not isinstance(metadata, dict) or metadata.get("format_version") != INDEX_FORMAT_VERSION:
            raise ImpedanceDiffusionError(f"{directory}: unsupported index format")
        if metadata.get("index_sha256") != hashlib.sha256(data).hexdigest():
            raise ImpedanceDiffusionError(f"{directory}: {INDEX_FILE} does not match {METADATA_FILE}")
        try:
            entries = [
                IndexEntry(
                    str(e["text"]), str(e["kind"]), str(e["name"]), tuple(str(c) for c in e["classes"])
                )
                for e in metadata["entries"]
            ]
            index = faiss.deserialize_index(np.frombuffer(data, dtype=np.uint8).copy())
        except (KeyError, TypeError, RuntimeError) as exc:
            raise ImpedanceDiffusionError(f"{directory}: corrupt retrieval index: {exc}") from exc
        if any(e.kind not in ENTRY_KINDS for e in entries) or index.d != metadata.get("embedding_dim"):
            raise ImpedanceDiffusionError(f"{directory}: corrupt retrieval index metadata")
        return cls(index, entries, metadata)


def load_or_build_index(
    database: ImpedanceDatabase,
    embedder: TextEmbedder,
    directory: str | Path | None = None,
    rebuild: bool = False,
) -> DescriptionIndex:
    """The index for ``database`` and ``embedder``: loaded from ``directory`` when it matches, else rebuilt.

    Args:
        database: the impedance database.
        embedder: the text embedder.
        directory: the cache folder; None uses :func:`default_cache_dir`.
        rebuild: rebuild even when the cached index matches.

    Returns:
        The index; a rebuilt one is saved to ``directory`` (a failure to save is logged, not raised).
    """
    directory = Path(directory) if directory is not None else default_cache_dir()
    if not rebuild and (directory / METADATA_FILE).exists():
        try:
            index = DescriptionIndex.load(directory)
        except ImpedanceDiffusionError as exc:
            logger.warning("rebuilding the retrieval index: %s", exc)
        else:
            reason = index.matches(database, embedder)
            if reason is None:
                logger.debug("loaded retrieval index from %s", directory)
                return index
            logger.info("retrieval index in %s is stale (%s): rebuilding", directory, reason)
    index = DescriptionIndex.build(database, embedder)
    try:
        index.save(directory)
    except OSError as exc:
        logger.warning("could not save the retrieval index to %s: %s", directory, exc)
    return index
