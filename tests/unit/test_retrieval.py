"""Retrieval: embedder, FAISS index cache, retriever decisions, query accuracy over rag_queries.yaml."""

import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")

import dataclasses
import hashlib
import json
import re

import numpy as np
import pytest

from impedance_diffusion.errors import ConfigError, ImpedanceDiffusionError
from impedance_diffusion.perception.base import DetectedObject
from impedance_diffusion.retrieval.database import load_database
from impedance_diffusion.retrieval.embedder import DEFAULT_MODEL_NAME, SentenceEmbedder, TextEmbedder
from impedance_diffusion.retrieval.index import (
    INDEX_FILE,
    METADATA_FILE,
    DescriptionIndex,
    default_cache_dir,
    load_or_build_index,
)
from impedance_diffusion.retrieval.retriever import (
    Retriever,
    RetrieverConfig,
    default_queries_path,
    evaluate_queries,
    load_queries,
)
from impedance_diffusion.semantics.perceive import resolve_objects


class BagOfWords:
    """A deterministic stand-in embedder: hashed word counts, L2-normalised. Counts its calls."""

    def __init__(self, dim: int = 256, model_name: str = "test/bag-of-words") -> None:
        self.dim = dim
        self.model_name = model_name
        self.calls = 0

    def encode(self, texts):
        self.calls += 1
        out = np.zeros((len(texts), self.dim), np.float32)
        for row, text in enumerate(texts):
            for word in re.findall(r"[a-z]+", text.lower()):
                out[row, int(hashlib.md5(word.encode()).hexdigest(), 16) % self.dim] += 1.0
        norms = np.linalg.norm(out, axis=1, keepdims=True)
        return out / np.maximum(norms, 1e-12)


@pytest.fixture(scope="module")
def db():
    return load_database()


# --- index cache (fake embedder: no model needed) ---------------------------------------------------------


def test_fake_embedder_satisfies_the_protocol():
    assert isinstance(BagOfWords(), TextEmbedder)
    assert isinstance(SentenceEmbedder(), TextEmbedder)


def test_index_is_saved_loaded_and_reused(tmp_path, db):
    embedder = BagOfWords()
    index = load_or_build_index(db, embedder, tmp_path)
    assert embedder.calls == 1
    n_texts = sum(len(c.descriptions) for c in db.classes) + sum(len(s.descriptions) for s in db.scenarios)
    assert len(index) == n_texts + len(db.ignore)
    metadata = json.loads((tmp_path / METADATA_FILE).read_text())
    assert metadata["embedding_model"] == "test/bag-of-words" and metadata["embedding_dim"] == 256
    assert metadata["database_version"] == "1.0.0" and metadata["database_hash"] == db.content_hash
    assert metadata["entries"][0] == {
        "text": "a cylinder",
        "kind": "class",
        "name": "cylinder",
        "classes": ["cylinder"],
    }
    assert {p.name for p in tmp_path.iterdir()} == {INDEX_FILE, METADATA_FILE}  # no temporary files left

    again = load_or_build_index(db, embedder, tmp_path)
    assert embedder.calls == 1  # loaded, not rebuilt
    assert again.entries == index.entries
    query = embedder.encode(["a shopping cart"])
    np.testing.assert_array_equal(again.search(query, 3)[1], index.search(query, 3)[1])


def test_index_is_rebuilt_when_stale_or_corrupt(tmp_path, db):
    embedder = BagOfWords()
    load_or_build_index(db, embedder, tmp_path)
    assert embedder.calls == 1
    other = BagOfWords(model_name="test/other-model")
    load_or_build_index(db, other, tmp_path)  # another embedding model
    assert other.calls == 1
    assert json.loads((tmp_path / METADATA_FILE).read_text())["embedding_model"] == "test/other-model"

    extended = dataclasses.replace(db, version="1.0.1")  # same content, new version string
    assert extended.content_hash != db.content_hash
    load_or_build_index(extended, other, tmp_path)
    assert other.calls == 2

    data = bytearray((tmp_path / INDEX_FILE).read_bytes())
    data[-1] ^= 0xFF
    (tmp_path / INDEX_FILE).write_bytes(bytes(data))  # index no longer matches its metadata hash
    load_or_build_index(extended, other, tmp_path)
    assert other.calls == 3
    load_or_build_index(extended, other, tmp_path)
    assert other.calls == 3  # and the rewritten cache is good again

    (tmp_path / METADATA_FILE).write_text("{not json")
    load_or_build_index(extended, other, tmp_path)
    assert other.calls == 4
    with pytest.raises(ImpedanceDiffusionError):
        DescriptionIndex.load(tmp_path / "nothing-here")


def test_default_cache_dir_honours_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("IMPDIFF_CACHE_DIR", str(tmp_path))
    assert default_cache_dir() == tmp_path / "rag"
    monkeypatch.delenv("IMPDIFF_CACHE_DIR")
    assert default_cache_dir().parts[-3:] == (".cache", "impedance_diffusion", "rag")


# --- retriever decisions (fake embedder) ------------------------------------------------------------------


@pytest.fixture
def fake_retriever(db):
    return Retriever(db, BagOfWords(), use_cache=False)


def test_query_ranks_distinct_classes(fake_retriever):
    (hits,) = fake_retriever.query(["a shopping cart"], k=3)
    assert len(hits) == 3 and len({h.class_name for h in hits}) == 3
    assert hits[0].class_name == "trolley" and hits[0].text == "a shopping cart"
    assert hits[0].score == pytest.approx(1.0, abs=1e-5)
    assert [h.score for h in hits] == sorted((h.score for h in hits), reverse=True)
    assert all(h.kind == "class" for h in hits)
    assert len(fake_retriever.query(["a chair"], k=50)[0]) == 5
    (with_scenarios,) = fake_retriever.query(["cylinders and a gate"], k=2, include_scenarios=True)
    assert with_scenarios[0].kind == "scenario" and with_scenarios[0].classes == ("cylinder", "gate")
    assert fake_retriever.query([], k=3) == []
    with pytest.raises(TypeError):
        fake_retriever.query("a chair")
    with pytest.raises(ValueError):
        fake_retriever.query(["a chair"], k=0)


def test_below_threshold_is_unknown_with_conservative_parameters(fake_retriever, db):
    name, params = fake_retriever.resolve("zebra xylophone")
    assert name == "unknown" and params == db.conservative and params.soft
    name, params = fake_retriever.resolve("a person")
    assert name == "human" and params.drone_drone.stiffness_n_per_m == 1
    strict = Retriever(db, BagOfWords(), config=RetrieverConfig(threshold=0.99), use_cache=False)
    assert strict.resolve("a person standing near something")[0] == "unknown"


def test_config_validation():
    with pytest.raises(ConfigError, match="threshold"):
        RetrieverConfig(threshold=1.5)
    with pytest.raises(ConfigError, match="min_margin"):
        RetrieverConfig(min_margin=-0.1)
    with pytest.raises(ConfigError, match="ignore_margin"):
        RetrieverConfig(ignore_margin=float("nan"))


def test_index_that_does_not_fit_is_refused(db):
    index = DescriptionIndex.build(db, BagOfWords(model_name="test/a"))
    with pytest.raises(ConfigError, match="embedding_model"):
        Retriever(db, BagOfWords(model_name="test/b"), index=index)


def test_resolve_objects_uses_known_detector_classes(fake_retriever):
    objects = [
        DetectedObject("thing", 1.0, 2.0, class_name="gate"),
        DetectedObject("a shopping cart", 3.0, 4.0),
        DetectedObject("blob", 5.0, 6.0, class_name="not_a_class"),
        DetectedObject("a drone", 7.0, 8.0),
    ]
    first, second, third, fourth = resolve_objects(fake_retriever, objects)
    assert (first.class_name, first.score) == ("gate", 1.0)
    assert second.class_name == "trolley" and second.matched_text == "a shopping cart"
    assert third.phrase == "blob" and third.class_name == "unknown" and not third.ignored
    assert fourth.ignored  # an 'ignore' phrase of the database: not an obstacle
    assert not any(r.ignored for r in (first, second))


# --- the real sentence model --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def embedder():
    return SentenceEmbedder().load()


@pytest.fixture(scope="module")
def retriever(db, embedder):
    return Retriever(db, embedder, use_cache=False)


def test_sentence_embedder_offline_normalised_and_consistent(embedder):
    assert os.environ["HF_HUB_OFFLINE"] == "1"
    assert embedder.model_name == DEFAULT_MODEL_NAME and embedder.dim == 384 and embedder.loaded
    texts = ["a red chair", "a person walking", "a tall pole"]
    short = embedder.encode(texts)  # direct forward path
    long = embedder.encode(texts * 4)[:3]  # batched sentence-transformers path
    assert short.shape == (3, 384) and short.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(short, axis=1), 1.0, atol=1e-5)
    np.testing.assert_allclose(short, long, atol=1e-4)
    assert float(short[0] @ short[1]) < float(short[0] @ embedder.encode(["an office chair"])[0])
    assert embedder.encode([]).shape == (0, 384)
    with pytest.raises(TypeError):
        embedder.encode("a chair")


def test_missing_model_folder_is_a_clear_error(tmp_path):
    with pytest.raises(ImpedanceDiffusionError, match="does not exist"):
        SentenceEmbedder(model_path=tmp_path / "missing").encode(["x"])


def test_query_accuracy_on_the_packaged_queries(retriever):
    queries = load_queries()
    assert len(queries) >= 100
    result = evaluate_queries(retriever, default_queries_path())
    assert result["n"] == len(queries)
    assert result["query_accuracy"] >= 0.97, result["failures"]


def test_typical_decisions(retriever, db):
    assert retriever.resolve("a shopping cart")[0] == "trolley"
    name, params = retriever.resolve("a person standing")
    assert name == "human" and params == db.get_class("human").params
    name, params = retriever.resolve("a cardboard box")
    assert name == "unknown" and params == db.conservative
    scene = retriever.resolve_scene(
        "The image shows two chairs and a person near the gate on the white background."
    )
    assert scene.classes == ("chair", "human", "gate")
    assert [o.count for o in scene.objects] == [2, 1, None]
    assert scene.parameters["gate"] == db.get_class("gate").params
    scene = retriever.resolve_scene("cylinders and a gate")
    assert scene.scenario is not None and scene.scenario.classes == ("cylinder", "gate")
    assert retriever.resolve_scene("The drones are at the bottom of the white background.").objects == ()


def test_repeated_query_gives_the_same_hits(retriever):
    """The case ``scripts/bench_retrieval.py`` times (uncached and cached); here only the answers are checked."""
    texts = [f"a {colour} office chair number {i}" for i, colour in enumerate(["red", "blue", "green"] * 7)]
    retriever.query(["warm up"])
    first = [retriever.query([text], k=3)[0] for text in texts]  # distinct texts: no cache hits
    assert all(len(hits) == 3 and hits[0].class_name == "chair" for hits in first)
    assert retriever.query([texts[0]], k=3)[0] == first[0]  # cached embedding, same answer
