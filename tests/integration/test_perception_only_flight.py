"""Flights whose controller reads only the perceived world, while the simulator keeps the true scenario."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from impedance_diffusion.cli.main import main
from impedance_diffusion.flight.loop import FlightConfig, fly
from impedance_diffusion.perception.embedded import EmbeddedReader
from impedance_diffusion.planning.scenario_planning import ScenarioAStarPlanner, plan_on_scenario
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.semantics.world import ClassNameResolver, perceive_world
from impedance_diffusion.world.camera import OrthoTopCamera, PinholeCeilingCamera
from impedance_diffusion.world.render import render_topview
from impedance_diffusion.world.scenario import Arena, Obstacle, Scenario, SwarmSettings
from impedance_diffusion.world.scenario_io import load_scenario

PAPER = Path(__file__).resolve().parents[2] / "scenarios" / "paper"
TABLE = default_parameter_table()
QUIET = FlightConfig(write_plots=False, write_animation=False, max_time_s=40.0)
POLE = Obstacle("pole", "cylinder", 1.75, 1.75, radius_m=0.12, height_m=2.0)
SCENARIO = Scenario("probe", Arena(3.5, 3.5, 1.0), (POLE,), (0.6, 1.75), (2.9, 1.75), SwarmSettings(2))
AROUND = np.array([[0.6, 1.75], [1.2, 1.75], [1.75, 2.35], [2.3, 1.75], [2.9, 1.75]])


def test_perceived_in_place_flies_exactly_like_the_truth():
    truth = fly(SCENARIO, AROUND, TABLE, QUIET)
    seen = fly(SCENARIO, AROUND, TABLE, QUIET, perceived_obstacles=(replace(POLE, name="cylinder_1"),))
    assert truth.success and seen.success
    np.testing.assert_allclose(seen.log.pos_m, truth.log.pos_m)
    np.testing.assert_allclose(seen.log.pair_deflection_m, truth.log.pair_deflection_m)


def test_the_controller_flies_the_misplaced_obstacle_and_the_simulator_reports_the_true_contact():
    misplaced = (replace(POLE, name="cylinder_1", y_m=3.1),)
    result = fly(SCENARIO, AROUND, TABLE, QUIET, perceived_obstacles=misplaced)
    assert not result.success and result.failure_reason == "collision"
    assert {c.other for c in result.collisions} == {"pole"}  # the true obstacle, by its scenario name
    # the log keeps the true obstacle (its position and columns), the controller saw no obstacle near the
    # swarm: no follower was deflected by the (true) pole it hit
    assert result.log.obstacle_names == ("pole",)
    np.testing.assert_allclose(result.log.obstacle_xy_m[-1], [[1.75, 1.75]])
    assert float(np.abs(result.log.pair_deflection_m).max()) == 0.0
    truth = fly(SCENARIO, AROUND, TABLE, QUIET)
    assert float(truth.log.pair_deflection_m.max()) > 0.0


def test_a_perceived_pose_stream_drives_the_controller():
    calls = []

    def stream(t_s: float) -> np.ndarray:
        calls.append(t_s)
        return np.array([[1.75, 3.1]])  # always far from the pole

    result = fly(
        SCENARIO,
        AROUND,
        TABLE,
        QUIET,
        perceived_obstacles=(replace(POLE, name="c"),),
        perceived_positions=stream,
    )
    assert calls and calls[0] == 0.0
    assert result.failure_reason == "collision"


def test_paper_scenario_from_its_pinhole_render_perceived_planned_and_flown():
    scenario = load_scenario(PAPER / "e4_a.yaml")
    camera = PinholeCeilingCamera(width_px=960, height_px=540)
    world = perceive_world(
        render_topview(scenario, camera),
        camera,
        EmbeddedReader.from_pretrained(),
        ClassNameResolver(TABLE),
        scenario.arena,
    )
    perceived = world.to_scenario(scenario.arena, scenario.start_m, scenario.goal_m, scenario.swarm)
    path = plan_on_scenario(ScenarioAStarPlanner(), perceived).path_m
    result = fly(scenario, path, world.parameters, QUIET, perceived_obstacles=world.obstacles)
    assert result.success, result.failure_reason
    assert result.collisions == []


@pytest.fixture
def box_image(tmp_path) -> Path:
    scenario = load_scenario(PAPER / "e1_a.yaml")
    crate = Obstacle("crate", "unknown", 2.8, 0.7, yaw_rad=0.4, length_m=1.0, width_m=0.7, height_m=0.8)
    scenario = replace(scenario, obstacles=scenario.obstacles + (crate,))
    path = tmp_path / "e1_box.png"
    Image.fromarray(render_topview(scenario, OrthoTopCamera(3.5, 3.5, 400, 400))).save(path)
    return path


def test_cli_perceive_scenario_out_writes_a_scenario_that_validates(box_image, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("IMPDIFF_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "scene.yaml"
    code = main(
        [
            "perceive",
            "--image",
            str(box_image),
            "--camera",
            "ortho:3.5,3.5",
            "--scenario-out",
            str(out),
            "--json",
        ]
    )
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    kinds = sorted(o["kind"] for o in result["obstacles"])
    assert kinds == ["cylinder", "gate", "unknown"]
    assert main(["scenario", "validate", str(out)]) == 0
    scenario = load_scenario(out)
    assert {o.kind for o in scenario.obstacles} == {"cylinder", "gate", "unknown"}
    assert scenario.start_m == tuple(result["start_m"])


def test_cli_scenario_out_needs_a_camera(box_image, tmp_path, capsys):
    code = main(["perceive", "--image", str(box_image), "--scenario-out", str(tmp_path / "s.yaml")])
    assert code != 0
    assert "--camera" in capsys.readouterr().err
