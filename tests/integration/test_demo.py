"""`impdiff demo`: `impdiff run` on the shipped photoreal 1920x1080 ceiling images of E6 (perceive, plan, fly)."""

from __future__ import annotations

import json
import math

from impedance_diffusion.assets import demo_scenario
from impedance_diffusion.cli.main import main
from impedance_diffusion.world.scenario_io import load_scenario


def test_demo_flies_e6_with_the_perceived_world(tmp_path, monkeypatch):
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
    perceived = json.loads((out / "perception.json").read_text())["obstacles"]
    truth = load_scenario(demo_scenario())
    assert len(perceived) == len(truth.obstacles) == 5  # the empty arena's change mask: no floor texture
    for obstacle in truth.obstacles:  # pole_1..4 and the person: each seen where it stands, with a footprint
        match = min(perceived, key=lambda o: math.hypot(o["x_m"] - obstacle.x_m, o["y_m"] - obstacle.y_m))
        # the 2 m poles lean outward in the image and their footprints follow the silhouette a little
        assert math.hypot(match["x_m"] - obstacle.x_m, match["y_m"] - obstacle.y_m) < 0.15, obstacle.name
        assert match["bounding_radius_m"] >= obstacle.bounding_radius_m(), obstacle.name
        # the poles are named; the person, grown by its shadow past any person's size, may be `unknown`
        assert match["class"] in ((obstacle.kind,) if obstacle.kind == "cylinder" else ("human", "unknown"))
    plan = json.loads((out / "plan.json").read_text())
    assert plan["planner"] == "diffusion" and plan["goal_error_m"] < 1e-9 and plan["collision_ratio"] <= 0.1
    mission = json.loads((out / "mission.json").read_text())
    assert mission["camera"] == "PinholeCeilingCamera" and mission["image_size_px"] == [1920, 1080]
    assert mission["ground_truth"] == "scenario" and mission["scenario"] == "E6_A"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["success"] and metrics["collisions"] == 0
    assert all(gap > 0.0 for gap in metrics["min_clearance_m"].values())  # body-to-surface gaps
    # the plan keeps the person margin from the person, named or not, and the flight about its clearance
    assert metrics["min_clearance_m"]["human"] >= 0.25
