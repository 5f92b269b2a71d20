"""The semantic verbs end to end with the shipped detector and the real Sentence-BERT model."""

from __future__ import annotations

import json

import numpy as np

from impedance_diffusion.cli.main import main
from impedance_diffusion.flight.loop import FlightConfig, fly
from impedance_diffusion.pipeline import perceive_scenario
from impedance_diffusion.planning.scenario_planning import reference_plan
from impedance_diffusion.world.scenario_io import load_scenario

from ..conftest import PAPER_SCENARIOS


def test_perceive_scenario_json(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("IMPDIFF_CACHE_DIR", str(tmp_path))
    assert main(["perceive", "--scenario", str(PAPER_SCENARIOS / "e6_a.yaml"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert sorted(o["class"] for o in out["objects"]) == ["cylinder"] * 4 + ["human"]
    assert {o["name"]: o["class"] for o in out["obstacles"]}["person"] == "human"
    human = out["parameters"]["human"]["values"]
    assert human["drone_obstacle"]["stiffness_n_per_m"] == 16 and human["obstacle_deflection_m"] == 1
    person = next(o for o in out["objects"] if o["class"] == "human")
    assert abs(person["x_m"] - 1.85) < 0.05 and abs(person["y_m"] - 1.75) < 0.05


def test_rag_query_ranks_each_text(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("IMPDIFF_CACHE_DIR", str(tmp_path))
    assert main(["rag", "query", "a shopping cart", "someone walking by", "--json", "--k", "2"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [item["query"] for item in out] == ["a shopping cart", "someone walking by"]
    assert out[0]["results"][0]["class"] == "trolley" and out[1]["results"][0]["class"] == "human"
    assert out[0]["results"][0]["score"] >= out[0]["results"][1]["score"]


def test_perceived_parameters_fly_e7_without_collision(tmp_path, monkeypatch):
    monkeypatch.setenv("IMPDIFF_CACHE_DIR", str(tmp_path))
    scenario = load_scenario(PAPER_SCENARIOS / "e7_a.yaml")
    perception = perceive_scenario(scenario)
    assert [a.class_name for a in perception.assignments] == [o.kind for o in scenario.obstacles]
    quiet = FlightConfig(write_plots=False, write_animation=False)
    result = fly(
        scenario, reference_plan(scenario).path_m, perception.parameters, quiet, rng=np.random.default_rng(1)
    )
    assert result.success and result.metrics["collisions"] == 0


def test_rag_build_writes_index_and_metadata(tmp_path, capsys):
    folder = tmp_path / "index"
    assert main(["rag", "build", "--index-dir", str(folder)]) == 0
    meta = json.loads((folder / "metadata.json").read_text())
    assert (folder / "index.faiss").stat().st_size > 0
    assert meta["embedding_model"].endswith("all-MiniLM-L6-v2") and meta["embedding_dim"] == 384
    assert len(meta["entries"]) > 50 and meta["database_hash"]
    assert "built" in capsys.readouterr().out
