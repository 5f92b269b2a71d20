"""`impdiff demo`: `impdiff run` on the shipped 1920x1080 ceiling image of E6 (perceive, retrieve, plan, fly)."""

from __future__ import annotations

import json

from impedance_diffusion.cli.main import main


def test_demo_flies_e6_with_perceived_parameters(tmp_path, monkeypatch):
    monkeypatch.setenv("IMPDIFF_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out)]) == 0
    for name in (
        "scene.png",
        "perception.json",
        "overlay.png",
        "path.csv",
        "plan.json",
        "trajectory.csv",
        "metrics.json",
        "top_view.png",
        "time_series.png",
        "flight.gif",
        "mission.json",
    ):
        assert (out / name).is_file(), name
    perception = json.loads((out / "perception.json").read_text())
    assert {o["name"]: o["class"] for o in perception["obstacles"]} == {
        "pole_1": "cylinder",
        "pole_2": "cylinder",
        "person": "human",
        "pole_3": "cylinder",
        "pole_4": "cylinder",
    }
    plan = json.loads((out / "plan.json").read_text())
    assert plan["planner"] == "diffusion" and plan["goal_error_m"] < 1e-9 and plan["collision_ratio"] <= 0.1
    mission = json.loads((out / "mission.json").read_text())
    assert mission["camera"] == "PinholeCeilingCamera" and mission["image_size_px"] == [1920, 1080]
    assert mission["ground_truth"] == "scenario" and mission["scenario"] == "E6_A"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["success"] and metrics["collisions"] == 0
    assert all(gap > 0.0 for gap in metrics["min_clearance_m"].values())  # body-to-surface gaps
