"""Retrieval: a VLM's words -> obstacle classes -> impedance parameters.

A :class:`Retriever` embeds query texts with Sentence-BERT, searches the FAISS index of database
descriptions and maps each query to a class. Below a similarity threshold the answer is the explicit class
``"unknown"`` with the conservative parameters. A free-text scene description naming several obstacles is
split into object phrases and each phrase is resolved on its own (:meth:`Retriever.resolve_scene`).
"""

from __future__ import annotations

import logging
import math
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from impedance_diffusion.errors import ConfigError, field_error
from impedance_diffusion.retrieval.database import ImpedanceDatabase, load_database, read_yaml
from impedance_diffusion.retrieval.embedder import SentenceEmbedder, TextEmbedder
from impedance_diffusion.retrieval.index import DescriptionIndex, load_or_build_index
from impedance_diffusion.retrieval.parameters import UNKNOWN_CLASS, ImpedanceParameters, ParameterTable
from impedance_diffusion.text import split_object_phrases

logger = logging.getLogger(__name__)

EMBEDDING_CACHE_SIZE = 4096
"""Query embeddings kept per retriever (repeated labels such as "chair" skip the model)."""


@dataclass(frozen=True)
class RetrieverConfig:
    """Decision thresholds of the retriever (cosine similarities in [-1, 1]).

    Attributes:
        threshold: a phrase resolves to its best class only when the similarity reaches this; below it the
            phrase is ``"unknown"`` (conservative parameters).
        min_margin: the best class must beat the best *other* class by at least this much, else the phrase
            is ``"unknown"`` (0 disables the check).
        ignore_threshold: in scene descriptions, a phrase matching an ``ignore`` phrase (background, drones,
            walls) with at least this similarity, better than any class, is dropped as naming no obstacle...
        ignore_margin: ...except that a phrase that does resolve to a class is dropped only when the ignore
            phrase beats the class by more than this margin (keeping an obstacle is the safer mistake).
        scenario_threshold: minimal similarity for reporting a scenario-level match of a whole description.
    """

    threshold: float = 0.5
    min_margin: float = 0.0
    ignore_threshold: float = 0.5
    ignore_margin: float = 0.15
    scenario_threshold: float = 0.6

    def __post_init__(self) -> None:
        for name in ("threshold", "min_margin", "ignore_threshold", "ignore_margin", "scenario_threshold"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise field_error("RetrieverConfig", name, value, "must be a finite number")
            low = 0.0 if name in ("min_margin", "ignore_margin") else -1.0
            if not low <= value <= 1.0:
                raise field_error("RetrieverConfig", name, value, f"must be in [{low:g}, 1]")


@dataclass(frozen=True)
class RetrievalHit:
    """One retrieved database entry.

    Attributes:
        class_name: the class (for ``kind == "scenario"``: the scenario's name; see ``classes``).
        score: cosine similarity between the query and ``text``, in [-1, 1].
        text: the database description that matched best for this entry.
        classes: the classes the entry stands for (``(class_name,)`` for a class).
        kind: ``"class"`` or ``"scenario"``.
    """

    class_name: str
    score: float
    text: str
    classes: tuple[str, ...] = ()
    kind: str = "class"


@dataclass(frozen=True)
class PhraseResolution:
    """The decision for one object phrase.

    Attributes:
        phrase: the query text.
        class_name: the resolved class, or ``"unknown"``.
        score: similarity of the best class match (1.0 when a detector already named a known class).
        matched_text: the database description that matched best ("" when none).
        params: the class's parameters (conservative for ``"unknown"``).
        count: how many such obstacles the phrase states, None when it does not say.
        ignored: True when the phrase names no obstacle (an ``ignore`` phrase matched clearly better than any
            class, see :class:`RetrieverConfig`).
    """

    phrase: str
    class_name: str
    score: float
    matched_text: str
    params: ImpedanceParameters
    count: int | None = None
    ignored: bool = False


@dataclass(frozen=True)
class SceneResolution:
    """The decisions for a whole scene description.

    Attributes:
        text: the description.
        objects: one resolution per object phrase (ignored phrases left out), in order of appearance.
        scenario: the best scenario-level match of the whole text, if above the scenario threshold.
    """

    text: str
    objects: tuple[PhraseResolution, ...]
    scenario: RetrievalHit | None = None

    @property
    def classes(self) -> tuple[str, ...]:
        """The distinct classes found (``"unknown"`` included), in order of first appearance."""
        return tuple(dict.fromkeys(o.class_name for o in self.objects))

    @property
    def parameters(self) -> dict[str, ImpedanceParameters]:
        """Class name -> parameters for every class found."""
        return {o.class_name: o.params for o in self.objects}


class Retriever:
    """Sentence-BERT + FAISS retrieval over an impedance database.

    Args:
        database: the database; None loads the packaged default (Table I).
        embedder: the text embedder; None uses the bundled all-MiniLM-L6-v2 (loaded on first use).
        config: decision thresholds.
        index: a ready index; None loads the cached one from ``index_dir`` or builds it.
        index_dir: cache folder of the index; None uses ``$IMPDIFF_CACHE_DIR/rag`` or
            ``~/.cache/impedance_diffusion/rag``.
        use_cache: False builds the index in memory without reading or writing any cache.
    """

    def __init__(
        self,
        database: ImpedanceDatabase | None = None,
        embedder: TextEmbedder | None = None,
        config: RetrieverConfig | None = None,
        index: DescriptionIndex | None = None,
        index_dir: str | Path | None = None,
        use_cache: bool = True,
    ) -> None:
        self.database = database if database is not None else load_database()
        self.embedder = embedder if embedder is not None else SentenceEmbedder()
        self.config = config if config is not None else RetrieverConfig()
        if index is None:
            if use_cache:
                index = load_or_build_index(self.database, self.embedder, index_dir)
            else:
                index = DescriptionIndex.build(self.database, self.embedder)
        reason = index.matches(self.database, self.embedder)
        if reason is not None:
            raise ConfigError(f"the retrieval index does not fit the database/embedder: {reason}")
        self.index = index
        self.table: ParameterTable = self.database.parameter_table()
        self._cache: OrderedDict[str, np.ndarray] = OrderedDict()

    def _embed(self, texts: Sequence[str]) -> np.ndarray:
        """Embeddings of ``texts``, (N, dim); the last ``EMBEDDING_CACHE_SIZE`` distinct texts are cached."""
        missing = list(dict.fromkeys(t for t in texts if t not in self._cache))
        if missing:
            for text, vector in zip(missing, self.embedder.encode(missing), strict=True):
                self._cache[text] = vector
        for text in texts:
            self._cache.move_to_end(text)
        while len(self._cache) > EMBEDDING_CACHE_SIZE:
            self._cache.popitem(last=False)
        return np.stack([self._cache[t] for t in texts]).astype(np.float32, copy=False)

    def _ranked(self, texts: Sequence[str]) -> list[list[tuple[float, int]]]:
        """For each text, every entry as ``(score, entry id)``, best first."""
        vectors = self._embed(texts)
        scores, ids = self.index.search(vectors, len(self.index))
        return [
            [(float(s), int(i)) for s, i in zip(row_s, row_i, strict=True) if i >= 0]
            for row_s, row_i in zip(scores, ids, strict=True)
        ]

    def _best_per_entry(self, ranked: list[tuple[float, int]], kinds: tuple[str, ...]) -> list[RetrievalHit]:
        hits: dict[tuple[str, str], RetrievalHit] = {}
        for score, i in ranked:
            entry = self.index.entries[i]
            key = (entry.kind, entry.name)
            if entry.kind in kinds and key not in hits:
                hits[key] = RetrievalHit(entry.name, score, entry.text, entry.classes, entry.kind)
        return list(hits.values())

    def query(
        self, texts: Sequence[str], k: int = 3, include_scenarios: bool = False
    ) -> list[list[RetrievalHit]]:
        """The ``k`` best distinct classes (and scenarios if asked) for each text.

        Args:
            texts: query texts (a list; a bare string is rejected).
            k: number of hits per text (>= 1).
            include_scenarios: also rank scenario entries (hits with ``kind == "scenario"``).

        Returns:
            One list per text of at most ``k`` :class:`RetrievalHit`, best first, one per class/scenario,
            each with the best-matching description of that class.
        """
        if isinstance(texts, str):
            raise TypeError("query() takes a list of strings")
        if k < 1:
            raise ValueError(f"k must be >= 1, got {k}")
        kinds = ("class", "scenario") if include_scenarios else ("class",)
        return [self._best_per_entry(r, kinds)[:k] for r in self._ranked(texts)] if texts else []

    def _decide(self, phrase: str, ranked: list[tuple[float, int]], count: int | None) -> PhraseResolution:
        hits = self._best_per_entry(ranked, ("class", "ignore"))
        classes = [h for h in hits if h.kind == "class"]
        ignore = next((h for h in hits if h.kind == "ignore"), None)
        best = classes[0] if classes else None
        best_score = best.score if best else -1.0
        margin = best_score - classes[1].score if len(classes) > 1 else 1.0
        if best is not None and best_score >= self.config.threshold and margin >= self.config.min_margin:
            name, lead = best.class_name, self.config.ignore_margin
        else:
            name, lead = UNKNOWN_CLASS, 0.0
        ignored = (
            ignore is not None
            and ignore.score >= self.config.ignore_threshold
            and ignore.score > best_score + lead
        )
        return PhraseResolution(
            phrase=phrase,
            class_name=name,
            score=best_score,
            matched_text=best.text if best else "",
            params=self.table.for_class(name),
            count=count,
            ignored=ignored,
        )

    def resolve_many(self, texts: Sequence[str]) -> list[PhraseResolution]:
        """Resolve each text (one obstacle phrase each) with one batched embedding call."""
        if isinstance(texts, str):
            raise TypeError("resolve_many() takes a list of strings")
        return (
            [self._decide(t, r, None) for t, r in zip(texts, self._ranked(texts), strict=True)]
            if texts
            else []
        )

    def resolve_phrase(self, text: str) -> PhraseResolution:
        """Resolve one obstacle phrase, with the score and the matched description."""
        return self.resolve_many([text])[0]

    def resolve(self, text: str) -> tuple[str, ImpedanceParameters]:
        """``(class name or "unknown", parameters)`` for one phrase; "unknown" gets the conservative set."""
        resolution = self.resolve_phrase(text)
        return resolution.class_name, resolution.params

    def resolve_scene(self, text: str) -> SceneResolution:
        """Resolve every obstacle a free-text scene description mentions.

        The text is split into object phrases (:func:`~impedance_diffusion.text.split_object_phrases`);
        each phrase is resolved; phrases that name no obstacle (see ``ignored``) are dropped. The whole text
        is also matched against the scenario entries (reported, not used to decide).
        """
        return self.resolve_scenes([text])[0]

    def resolve_scenes(self, texts: Sequence[str]) -> list[SceneResolution]:
        """:meth:`resolve_scene` for several descriptions with one batched embedding call."""
        if isinstance(texts, str):
            raise TypeError("resolve_scenes() takes a list of strings")
        split = [split_object_phrases(text) for text in texts]
        queries = [p.text for phrases in split for p in phrases]
        queries += [text for text in texts if text.strip()]
        ranked = iter(self._ranked(queries)) if queries else iter(())
        per_phrase = [[next(ranked) for _ in phrases] for phrases in split]
        results = []
        for text, phrases, ranks in zip(texts, split, per_phrase, strict=True):
            objects = []
            for phrase, rank in zip(phrases, ranks, strict=True):
                resolution = self._decide(phrase.text, rank, phrase.count)
                if resolution.ignored:
                    logger.debug("phrase %r names no obstacle", phrase.text)
                else:
                    objects.append(resolution)
            scenario = None
            if text.strip():
                scenarios = self._best_per_entry(next(ranked), ("scenario",))
                if scenarios and scenarios[0].score >= self.config.scenario_threshold:
                    scenario = scenarios[0]
            results.append(SceneResolution(text=text, objects=tuple(objects), scenario=scenario))
        return results

    def resolve_labelled(
        self, phrases: Sequence[str], class_names: Sequence[str | None]
    ) -> list[PhraseResolution]:
        """Resolve labelled phrases: a known class name is used as is, else its phrase is retrieved.

        This is how a detector's output is resolved: a detector that already names a class of the database
        needs no retrieval (score 1.0); an empty or unknown name falls back to retrieving the phrase.

        Args:
            phrases: one text per item (e.g. a detector's or a VLM's label).
            class_names: one class name per item (None or "" when the source names none), same length as
                ``phrases``.

        Returns:
            One resolution per item, in order; check ``ignored`` to drop non-obstacles (e.g. a VLM pointing
            at a drone).
        """
        if isinstance(phrases, str) or isinstance(class_names, str):
            raise TypeError("resolve_labelled() takes lists of strings")
        if len(phrases) != len(class_names):
            raise ValueError(f"got {len(phrases)} phrases but {len(class_names)} class names")
        pending = [i for i, name in enumerate(class_names) if not (name and self.table.is_known(name))]
        retrieved = dict(zip(pending, self.resolve_many([phrases[i] for i in pending]), strict=True))
        out = []
        for i, (phrase, class_name) in enumerate(zip(phrases, class_names, strict=True)):
            if i in retrieved or class_name is None:
                out.append(retrieved[i])
            else:
                name = class_name.strip().lower()
                out.append(PhraseResolution(phrase, name, 1.0, "", self.table.for_class(name)))
        return out


def default_queries_path() -> Path:
    """Path of the packaged evaluation queries (``data_files/rag_queries.yaml``)."""
    from importlib import resources

    return Path(str(resources.files("impedance_diffusion") / "data_files" / "rag_queries.yaml"))


def load_queries(path: str | Path | None = None) -> list[tuple[str, tuple[str, ...]]]:
    """Read an evaluation queries file: a list of ``(text, expected classes)``.

    File layout: ``queries: [{text: "...", expected: chair | [chair, human]}, ...]``.
    """
    path = Path(path) if path is not None else default_queries_path()
    data = read_yaml(path)
    items = data.get("queries") if isinstance(data, dict) else None
    if not isinstance(items, list) or not items:
        raise field_error(str(path), "queries", items, "must be a non-empty list")
    queries = []
    for i, item in enumerate(items):
        if not isinstance(item, dict) or set(item) != {"text", "expected"}:
            raise field_error(str(path), f"queries[{i}]", item, "must have exactly the keys text, expected")
        text, expected = item["text"], item["expected"]
        expected = [expected] if isinstance(expected, str) else expected
        if not isinstance(text, str) or not text.strip():
            raise field_error(str(path), f"queries[{i}].text", text, "must be a non-empty string")
        if not isinstance(expected, list) or not expected or not all(isinstance(e, str) for e in expected):
            raise field_error(
                str(path), f"queries[{i}].expected", expected, "must be a class or a list of classes"
            )
        queries.append((text, tuple(expected)))
    return queries


def evaluate_queries(retriever: Retriever, queries_file: str | Path | None = None) -> dict[str, Any]:
    """Retrieval accuracy over a queries file (default: the packaged ``rag_queries.yaml``).

    A query counts as correct when the set of classes :meth:`Retriever.resolve_scene` finds equals its
    expected set exactly (``unknown`` included).

    Returns:
        ``{"query_accuracy": float in [0, 1], "n": number of queries, "failures": [{"text", "expected",
        "got", "phrases"}]}``.
    """
    queries = load_queries(queries_file)
    failures = []
    scenes = retriever.resolve_scenes([text for text, _ in queries])
    for (text, expected), scene in zip(queries, scenes, strict=True):
        if set(scene.classes) != set(expected):
            failures.append(
                {
                    "text": text,
                    "expected": sorted(expected),
                    "got": sorted(scene.classes),
                    "phrases": [
                        (o.phrase, o.class_name, round(o.score, 3), o.matched_text) for o in scene.objects
                    ],
                }
            )
    n = len(queries)
    return {"query_accuracy": (n - len(failures)) / n, "n": n, "failures": failures}


def embedding_similarity(embedder: TextEmbedder, a: str, b: str) -> float:
    """Cosine similarity of two texts under ``embedder`` (a diagnostic helper)."""
    va, vb = embedder.encode([a, b])
    return float(np.dot(va, vb))
