"""`perceive`, `run` and the API read the same camera and arena flags and perceive the same world."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from PIL import Image

from impedance_diffusion.assets import data_file, demo_scenario
from impedance_diffusion.cli.main import main
from impedance_diffusion.image_io import read_image
from impedance_diffusion.perception.embedded import EmbeddedReader
from impedance_diffusion.pipeline import perceive_image_world
from impedance_diffusion.retrieval.retriever import Retriever
from impedance_diffusion.semantics.world import clip_into_arena
from impedance_diffusion.world.cameras import PinholeCeilingCamera, parse_camera_spec
from impedance_diffusion.world.render import render_topview
from impedance_diffusion.world.scenario import Arena, Obstacle
from impedance_diffusion.world.scenario_io import load_scenario

E6_IMAGE = str(data_file("e6_ceiling_1920x1080.png"))
FLAGS = ["--camera", "pinhole:4.4,78", "--arena", "3.5,3.5"]


def _numbers(obstacle: Obstacle) -> np.ndarray:
    keys = ("x_m", "y_m", "yaw_rad", "radius_m", "length_m", "width_m", "opening_m", "post_radius_m")
    return np.array([getattr(obstacle, k) for k in keys], dtype=float)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("IMPDIFF_CACHE_DIR", str(tmp_path / "cache"))


def test_cli_perceive_run_and_the_api_perceive_the_same_world(tmp_path, capsys, cache):
    scene = tmp_path / "perceived.yaml"
    assert main(["perceive", "--image", E6_IMAGE, *FLAGS, "--scenario-out", str(scene), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["arena_m"] == [3.5, 3.5]
    cli = load_scenario(scene).obstacles

    image = read_image(E6_IMAGE)
    camera, arena_m = parse_camera_spec("pinhole:4.4,78", image.shape[1], image.shape[0], (3.5, 3.5))
    arena = Arena(*arena_m)
    api = perceive_image_world(
        image, camera, arena, reader=EmbeddedReader.from_pretrained(), retriever=Retriever()
    )
    api_obstacles = tuple(clip_into_arena(o, arena) for o in api.obstacles)
    assert [(o.name, o.kind) for o in cli] == [(o.name, o.kind) for o in api_obstacles]
    for a, b in zip(cli, api_obstacles, strict=True):
        np.testing.assert_allclose(_numbers(a), _numbers(b), atol=1e-6, err_msg=a.name)

    out = tmp_path / "run"
    run = [
        "run",
        "--image",
        E6_IMAGE,
        *FLAGS,
        "--start",
        "0.8,1.75",
        "--goal",
        "2.7,1.75",
        "--planner",
        "astar",
    ]
    assert main([*run, "--out", str(out), "--no-animation", "--max-time-s", "2"]) in (0, 1)
    flown = json.loads((out / "perception.json").read_text())["obstacles"]
    assert [o["name"] for o in flown] == [o.name for o in cli]
    for seen, o in zip(flown, cli, strict=True):
        assert abs(seen["x_m"] - o.x_m) <= 5e-5 and abs(seen["y_m"] - o.y_m) <= 5e-5, o.name

    capsys.readouterr()
    assert main(["perceive", "--image", E6_IMAGE, *FLAGS, "--json"]) == 0  # no scenario: the same world
    plain = json.loads(capsys.readouterr().out)["obstacles"]
    assert [(o["name"], o["x_m"], o["y_m"]) for o in plain] == [
        (o["name"], o["x_m"], o["y_m"]) for o in printed["obstacles"]
    ]

    truth = load_scenario(demo_scenario())
    for obstacle in truth.obstacles:  # the arena is centred under the camera: each pole is where it stands
        nearest = min(np.hypot(o.x_m - obstacle.x_m, o.y_m - obstacle.y_m) for o in cli)
        assert nearest < 0.08, obstacle.name


def test_scenario_out_validates_for_an_arena_smaller_than_the_camera_view(tmp_path, capsys, cache):
    """The camera sees clutter beyond the arena; every footprint written is cut to the arena and loads."""
    truth = load_scenario(demo_scenario())
    wide = Obstacle("desk", "unknown", 1.75, 0.45, yaw_rad=0.3, length_m=4.6, width_m=0.8, height_m=0.8)
    world = replace(truth, obstacles=(*truth.obstacles, wide))
    camera = PinholeCeilingCamera(4.4, 78.0, 960, 540, (1.75, 1.75))
    path = tmp_path / "desk.png"
    Image.fromarray(render_topview(world, camera)).save(path)  # the desk runs off both sides of the arena
    scene = tmp_path / "s.yaml"
    # the floor colour model: the learned footprints miss most of a 4.6 m uniform desk (docs/benchmarks.md)
    argv = ["perceive", "--image", str(path), *FLAGS, "--footprints", "floor-colour"]
    code = main([*argv, "--scenario-out", str(scene), "--json"])
    assert code == 0, capsys.readouterr().err
    assert main(["scenario", "validate", str(scene)]) == 0
    loaded = load_scenario(scene)
    assert any(o.kind == "unknown" and o.length_m >= 3.0 for o in loaded.obstacles)


def test_mission_flags_without_a_camera_are_refused(capsys):
    assert main(["perceive", "--image", E6_IMAGE, "--arena", "3.5,3.5"]) == 2
    assert "--camera" in capsys.readouterr().err


def test_scenario_out_that_cannot_validate_says_why_and_writes_nothing(tmp_path, capsys, cache):
    scene = tmp_path / "s.yaml"
    code = main(
        ["perceive", "--image", E6_IMAGE, *FLAGS, "--start", "1.15,1.5", "--scenario-out", str(scene)]
    )
    assert code == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("impdiff")]
    assert len(err) == 1 and "no valid scenario" in err[0] and "start_m" in err[0], err
    assert not scene.exists()


def test_clip_into_arena_cuts_a_box_larger_than_the_arena():
    arena = Arena(3.5, 3.5)
    desk = Obstacle("d", "unknown", 1.75, 0.5, yaw_rad=0.2, length_m=5.0, width_m=0.6, height_m=0.8)
    cut = clip_into_arena(desk, arena)
    assert cut.yaw_rad == 0.0 and cut.length_m == pytest.approx(3.5)
    lo_y = 0.5 - (abs(np.sin(0.2)) * 2.5 + abs(np.cos(0.2)) * 0.3)
    assert cut.y_m - cut.width_m / 2 == pytest.approx(max(lo_y, 0.0))
    pole = Obstacle("p", "cylinder", 3.45, 1.0, radius_m=0.1, height_m=2.0)
    assert clip_into_arena(pole, arena).x_m == pytest.approx(3.4)  # moved in, not resized


def test_plan_image_writes_the_metres_run_would_use(tmp_path, capsys):
    out = tmp_path / "plan"
    ends = ["--start", "400,540", "--goal", "1500,540"]
    assert main(["plan", "--image", E6_IMAGE, *FLAGS, *ends, "--out", str(out)]) in (0, 1)
    path = np.loadtxt(out / "path.csv", delimiter=",", skiprows=1)
    camera, _ = parse_camera_spec("pinhole:4.4,78", 1920, 1080, (3.5, 3.5))
    expected = camera.pixels_to_metres(np.array([[400.0, 540.0], [1500.0, 540.0]]))
    np.testing.assert_allclose(path[[0, -1], :2], expected, atol=1e-3)
    centre = camera.pixels_to_metres(np.array([[959.5, 539.5]]))[0]
    np.testing.assert_allclose(centre, [1.75, 1.75])  # the arena is centred under the camera
