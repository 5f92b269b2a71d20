"""`--background` on `perceive`, `run` and `plan --image`: the same world as the API, size mismatches refused."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from impedance_diffusion.cli.main import main
from impedance_diffusion.perception.embedded import EmbeddedReader
from impedance_diffusion.pipeline import perceive_image_world
from impedance_diffusion.retrieval.retriever import Retriever
from impedance_diffusion.world.scenario import Arena
from tests.textured_scenes import ARENA_M, textured_scene

CAMERA = ["--camera", f"ortho:{ARENA_M},{ARENA_M}"]


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("IMPDIFF_CACHE_DIR", str(tmp_path / "cache"))


@pytest.fixture
def shots(tmp_path):
    scene = textured_scene(7, "wood")
    image, background = tmp_path / "scene.png", tmp_path / "empty.png"
    Image.fromarray(scene.image).save(image)
    Image.fromarray(scene.background).save(background)
    return scene, str(image), str(background)


def _error_lines(capsys) -> list[str]:
    return [line for line in capsys.readouterr().err.splitlines() if line.strip()]


def test_cli_perceive_and_run_with_a_background_perceive_what_the_api_does(tmp_path, capsys, cache, shots):
    scene, image, background = shots
    assert main(["perceive", "--image", image, *CAMERA, "--background", background, "--json"]) == 0
    cli = json.loads(capsys.readouterr().out)["obstacles"]
    api = perceive_image_world(
        scene.image,
        scene.camera,
        Arena(ARENA_M, ARENA_M),
        reader=EmbeddedReader.from_pretrained(),
        retriever=Retriever(),
        background=scene.background,
    ).to_dict()["obstacles"]
    assert cli == api and 2 <= len(cli) <= 4
    for drawn in scene.obstacles:  # the box and the person, each with a footprint where it was drawn
        centre = drawn.centre_m(scene.camera)
        assert min(np.hypot(o["x_m"] - centre[0], o["y_m"] - centre[1]) for o in cli) < 0.15, drawn.kind

    # without it the floor colour model takes the wood grain for obstacles
    assert main(["perceive", "--image", image, *CAMERA, "--footprints", "floor-colour", "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)["obstacles"]) > 10

    out = tmp_path / "run"
    run = ["run", "--image", image, *CAMERA, "--background", background, "--start", "0.8,0.8"]
    run += ["--goal", "2.8,0.8", "--planner", "astar", "--out", str(out), "--no-animation", "--max-time-s", "2"]
    assert main(run) in (0, 1), capsys.readouterr().err
    flown = json.loads((out / "perception.json").read_text())["obstacles"]
    assert flown == cli


def test_a_background_of_another_size_is_one_line_naming_both(tmp_path, capsys, shots):
    _, image, _ = shots
    small = tmp_path / "small.png"
    Image.fromarray(np.zeros((200, 300, 3), dtype=np.uint8)).save(small)
    for argv in (
        ["perceive", "--image", image, *CAMERA, "--background", str(small)],
        ["run", "--image", image, *CAMERA, "--background", str(small), "--start", "0.3,0.3", "--goal", "3,3"]
        + ["--out", str(tmp_path / "r")],
        ["plan", "--image", image, *CAMERA, "--background", str(small), "--start", "30,30", "--goal", "300,300"]
        + ["--out", str(tmp_path / "p")],
    ):
        assert main(argv) == 2, argv[0]
        lines = _error_lines(capsys)
        assert len(lines) == 1, lines
        assert "300 x 200" in lines[0] and "350 x 350" in lines[0] and str(small) in lines[0], lines[0]


def test_background_without_a_camera_is_refused(tmp_path, capsys, shots):
    _, image, background = shots
    assert main(["perceive", "--image", image, "--background", background]) == 2
    assert "--camera" in capsys.readouterr().err
    argv = ["plan", "--image", image, "--background", background, "--start", "30,30", "--goal", "300,300"]
    assert main([*argv, "--out", str(tmp_path / "p")]) == 2
    assert "--camera" in capsys.readouterr().err


def test_plan_image_with_a_background_never_returns_a_valid_plan_across_a_change(tmp_path, capsys, shots):
    scene, image, background = shots
    (box,) = [o for o in scene.obstacles if o.kind == "box"]
    v, u = np.nonzero(box.mask)
    left, right = max(u.min() - 40, 5), min(u.max() + 40, 344)  # either side of the box, through it
    row = int(v.mean())
    out = tmp_path / "plan"
    argv = ["plan", "--image", image, *CAMERA, "--background", background]
    argv += ["--start", f"{left},{row}", "--goal", f"{right},{row}", "--out", str(out), "--fallback", "astar"]
    assert main(argv) in (0, 1)
    plan = json.loads((out / "plan.json").read_text())
    assert plan["collides"] is not None  # the plan was checked against the changes (without: None)
    path = np.loadtxt(out / "path.csv", delimiter=",", skiprows=1)
    pixels = scene.camera.metres_to_pixels(path[:, :2])
    dense = np.concatenate([np.linspace(a, b, 20) for a, b in zip(pixels[:-1], pixels[1:], strict=True)])
    iu, iv = np.clip(np.rint(dense).astype(int), 0, 349).T
    if plan["valid"]:
        assert not box.mask[iv, iu].any(), "a valid plan crosses the box the background shows"
