"""FAISS index over the embedded database descriptions, cached on disk and rebuilt when stale.

A saved index is a folder with two files:

* ``index.faiss``: a FAISS ``IndexFlatIP`` over the unit-length embeddings (inner product = cosine);
* ``metadata.json``: format version, embedding model name, fingerprint and dimension, database version and
  content hash, the number and SHA-256 of the indexed entries, the SHA-256 of ``index.faiss`` and the list of
  indexed entries (text, kind, name, classes).

:func:`load_or_build_index` loads the folder when it fits the database and the embedder, and rebuilds (and
rewrites) it otherwise. "Fits" is decided against values computed live, never against hashes read from the
same folder: the database's content hash, the embedder's identity (:func:`embedder_identity`: the model
files' fingerprint for :class:`~impedance_diffusion.retrieval.embedder.SentenceEmbedder`), and the entries
the database gives now, compared in number and content with the entries and vectors the index holds.
``verify_sample`` re-embeds a few entries and compares them with the stored vectors.

The cache folder is created private to the user (0700); a folder (or file in it) that another user owns or
that others may write to is not trusted: the index is then built in memory and not saved there. Files are
written to a temporary name and moved into place with ``os.replace``, so a reader never sees half a file; the
index hash in the metadata catches a folder whose two files come from different builds.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import stat
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from impedance_diffusion.atomic_io import make_private_dir, write_bytes_atomic
from impedance_diffusion.errors import ImpedanceDiffusionError, short_repr
from impedance_diffusion.retrieval.database import ImpedanceDatabase
from impedance_diffusion.retrieval.embedder import TextEmbedder

logger = logging.getLogger(__name__)

INDEX_FORMAT_VERSION = 1
INDEX_FILE = "index.faiss"
METADATA_FILE = "metadata.json"
CACHE_ENV_VAR = "IMPDIFF_CACHE_DIR"
ENTRY_KINDS = ("class", "scenario", "ignore")
MAX_METADATA_BYTES = 64 * 2**20
"""A ``metadata.json`` larger than this is not read (the cache is rebuilt)."""
VECTOR_MATCH_MIN_COSINE = 0.999
"""A re-embedded entry must have at least this cosine similarity with its stored vector."""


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


def entries_digest(entries: list[IndexEntry] | tuple[IndexEntry, ...]) -> str:
    """SHA-256 (hex) of the canonical JSON of ``entries`` (texts, kinds, names, classes, in order)."""
    rows = [[e.text, e.kind, e.name, list(e.classes)] for e in entries]
    text = json.dumps(rows, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def embedder_identity(embedder: TextEmbedder) -> str:
    """The embedder's ``fingerprint`` (model name + model files' hash) when it has one, else its ``model_name``."""
    fingerprint = getattr(embedder, "fingerprint", None)
    return fingerprint if isinstance(fingerprint, str) and fingerprint else str(embedder.model_name)


def untrusted_reason(directory: Path) -> str | None:
    """Why the cache folder ``directory`` (or a file in it) must not be trusted; None when it may be.

    A folder owned by another user or writable by group or others, or an index file that is a link, is owned
    by another user or writable by others could hold an index planted by someone else. Not checked where the
    system has no user ids.
    """
    if not hasattr(os, "getuid"):
        return None
    uid = os.getuid()
    info = directory.stat()
    if info.st_uid != uid:
        return f"the folder is owned by uid {info.st_uid}, not {uid}"
    if info.st_mode & 0o022:
        return f"the folder has mode {stat.S_IMODE(info.st_mode):o}, writable by others (chmod 700 it)"
    for name in (INDEX_FILE, METADATA_FILE):
        try:
            file_info = (directory / name).lstat()
        except FileNotFoundError:
            continue
        if not stat.S_ISREG(file_info.st_mode):
            return f"{name} is not a regular file"
        if file_info.st_uid != uid or file_info.st_mode & 0o022:
            return f"{name} is owned by uid {file_info.st_uid} with mode {stat.S_IMODE(file_info.st_mode):o}"
    return None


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
            "embedding_fingerprint": embedder_identity(embedder),
            "embedding_dim": int(embedder.dim),
            "database_version": database.version,
            "database_hash": database.content_hash,
            "n_entries": len(entries),
            "entries_sha256": entries_digest(entries),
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
        """Why this index does not fit ``database`` and ``embedder`` (None when it fits).

        Every expected value is computed now from ``database`` and ``embedder``; the entries and the vector
        count the index actually holds are compared with the entries ``database`` gives, so metadata edited
        to carry the right hashes does not make an index of another database fit.
        """
        live_entries = database_entries(database)
        live_digest = entries_digest(live_entries)
        expected = {
            "format_version": INDEX_FORMAT_VERSION,
            "embedding_model": embedder.model_name,
            "embedding_fingerprint": embedder_identity(embedder),
            "embedding_dim": int(embedder.dim),
            "database_version": database.version,
            "database_hash": database.content_hash,
            "n_entries": len(live_entries),
            "entries_sha256": live_digest,
        }
        for key, value in expected.items():
            if self.metadata.get(key) != value:
                return f"{key} is {short_repr(self.metadata.get(key))}, expected {short_repr(value)}"
        if int(self.index.ntotal) != len(live_entries):
            return (
                f"the index holds {self.index.ntotal} vectors, the database gives {len(live_entries)} entries"
            )
        if int(self.index.d) != int(embedder.dim):
            return f"the index vectors have {self.index.d} values, the embedder gives {embedder.dim}"
        if entries_digest(self.entries) != live_digest:
            return "the indexed entries differ from the database's descriptions"
        return None

    def vectors_match(self, embedder: TextEmbedder, sample: int) -> str | None:
        """Why the stored vectors are not the embeddings of their entries (None when ``sample`` agree).

        Re-embeds ``sample`` entries spread evenly over the index (first and last included) and compares
        them with the stored vectors (cosine >= :data:`VECTOR_MATCH_MIN_COSINE`).
        """
        n = len(self.entries)
        if sample <= 0 or n == 0:
            return None
        ids = sorted({round(i * (n - 1) / max(sample - 1, 1)) for i in range(min(sample, n))})
        fresh = np.asarray(embedder.encode([self.entries[i].text for i in ids]), dtype=np.float32)
        stored = np.stack([self.index.reconstruct(int(i)) for i in ids]).astype(np.float32)
        cosines = np.sum(fresh * stored, axis=1)
        bad = [i for i, c in zip(ids, cosines, strict=True) if not c >= VECTOR_MATCH_MIN_COSINE]
        return f"the stored vectors of entries {bad[:5]} are not their embeddings" if bad else None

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
            if (directory / METADATA_FILE).stat().st_size > MAX_METADATA_BYTES:
                raise ImpedanceDiffusionError(
                    f"{directory}: {METADATA_FILE} is larger than {MAX_METADATA_BYTES} bytes"
                )
            metadata = json.loads((directory / METADATA_FILE).read_text(encoding="utf-8"))
            data = (directory / INDEX_FILE).read_bytes()
        except OSError as exc:
            reason = exc.strerror or type(exc).__name__
            raise ImpedanceDiffusionError(f"{directory}: cannot read the retrieval index: {reason}") from None
        except (ValueError, RecursionError):
            raise ImpedanceDiffusionError(f"{directory}: {METADATA_FILE} is not valid JSON") from None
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
            raise ImpedanceDiffusionError(
                f"{directory}: corrupt retrieval index ({type(exc).__name__})"
            ) from None
        if any(e.kind not in ENTRY_KINDS for e in entries) or index.d != metadata.get("embedding_dim"):
            raise ImpedanceDiffusionError(f"{directory}: corrupt retrieval index metadata")
        return cls(index, entries, metadata)


def load_or_build_index(
    database: ImpedanceDatabase,
    embedder: TextEmbedder,
    directory: str | Path | None = None,
    rebuild: bool = False,
    verify_sample: int = 0,
) -> DescriptionIndex:
    """The index for ``database`` and ``embedder``: loaded from ``directory`` when it matches, else rebuilt.

    Args:
        database: the impedance database.
        embedder: the text embedder.
        directory: the cache folder; None uses :func:`default_cache_dir`.
        rebuild: rebuild even when the cached index matches.
        verify_sample: also re-embed this many entries of a loaded index and compare them with its stored
            vectors (0: trust vectors whose entries, count and hashes fit).

    Returns:
        The index; a rebuilt one is saved to ``directory`` (a failure to save is logged, not raised). A
        folder that :func:`untrusted_reason` refuses is neither read nor written: the index is built in memory.
    """
    directory = Path(directory) if directory is not None else default_cache_dir()
    distrust = untrusted_reason(directory) if directory.is_dir() else None
    if distrust is not None:
        logger.warning("not using the retrieval index cache %s: %s", directory, distrust)
        return DescriptionIndex.build(database, embedder)
    if not rebuild and (directory / METADATA_FILE).exists():
        try:
            index = DescriptionIndex.load(directory)
        except ImpedanceDiffusionError as exc:
            logger.warning("rebuilding the retrieval index: %s", exc)
        else:
            reason = index.matches(database, embedder) or index.vectors_match(embedder, verify_sample)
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
