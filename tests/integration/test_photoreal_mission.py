"""A photoreal ceiling shot flown image first: fixed-camera shots, and what the diffusion planner plans on."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from impedance_diffusion.assets import demo_scenario as demo_scenario_path
from impedance_diffusion.cli.main import main
from impedance_diffusion.errors import ConfigError
from impedance_diffusion.perception.embedded import EmbeddedReader
from impedance_diffusion.pipeline import PLAN_INPUTS, MissionConfig, perceive_image_world
from impedance_diffusion.retrieval.retriever import Retriever
from impedance_diffusion.scenes.photoreal.ceiling_shots import render_ceiling_shots, straight_down_pinhole
from impedance_diffusion.world.cameras import PinholeCeilingCamera, parse_camera_spec
from impedance_diffusion.world.scenario import Arena
from impedance_diffusion.world.scenario_io import load_scenario

#: A small image of the documented ceiling camera (4.4 m, 78 deg diagonal): 56 px/m on the floor.
CEILING = PinholeCeilingCamera(width_px=480, height_px=270)


@pytest.fixture(scope="module")
def e6_shots():
    return render_ceiling_shots(load_scenario(demo_scenario_path()), straight_down_pinhole(CEILING), seed=5)


def test_the_empty_shot_differs_from_the_scene_only_at_the_obstacles(e6_shots):
    scenario = load_scenario(demo_scenario_path())
    assert e6_shots.scene.shape == e6_shots.empty.shape == (270, 480, 3)
    changed = np.abs(e6_shots.scene.astype(int) - e6_shots.empty.astype(int)).max(axis=-1) > 40
    rows, cols = np.nonzero(changed)
    floor_m = _pixels_to_floor(np.column_stack([cols, rows]).astype(float))
    distance_m = np.min([o.signed_distance_m(floor_m) for o in scenario.obstacles], axis=0)
    assert changed.sum() > 500  # the obstacles are there
    # and nothing else changed (floor, marks, light): a 2 m pole 0.75 m off the camera's axis leans 0.6 m
    # outward in the image, and its shadow falls beyond; nothing changes a metre from every obstacle
    assert np.mean(distance_m > 1.0) < 0.005


def _pixels_to_floor(points_px: np.ndarray) -> np.ndarray:
    camera, _ = parse_camera_spec("pinhole:4.4,78", CEILING.width_px, CEILING.height_px, (3.5, 3.5))
    return camera.pixels_to_metres(points_px)


def test_the_same_seed_gives_the_same_shots_and_another_seed_another_look():
    scenario = load_scenario(demo_scenario_path())
    lens = straight_down_pinhole(PinholeCeilingCamera(width_px=160, height_px=90))
    a, b = (render_ceiling_shots(scenario, lens, seed=2) for _ in range(2))
    c = render_ceiling_shots(scenario, lens, seed=3)
    assert np.array_equal(a.scene, b.scene) and np.array_equal(a.empty, b.empty)
    assert np.abs(a.empty.astype(int) - c.empty.astype(int)).mean() > 5


def test_plan_on_is_validated_and_refused_where_no_image_planner_reads_it(tmp_path, capsys, e6_shots):
    assert set(PLAN_INPUTS) == {"perceived", "image"}
    with pytest.raises(ConfigError, match="plan_on"):
        MissionConfig(plan_on="photo")
    image = tmp_path / "shot.png"
    Image.fromarray(e6_shots.scene).save(image)
    run = ["run", "--image", str(image), "--camera", "pinhole:4.4,78", "--arena", "3.5,3.5"]
    ends = ["--start", "0.8,1.75", "--goal", "2.7,1.75", "--out", str(tmp_path / "out")]
    assert main([*run, *ends, "--planner", "astar", "--plan-on", "image"]) == 2
    assert "--plan-on" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_with_its_empty_arena_every_obstacle_of_a_photoreal_shot_gets_a_footprint(e6_shots):
    camera, _ = parse_camera_spec("pinhole:4.4,78", CEILING.width_px, CEILING.height_px, (3.5, 3.5))
    scenario = load_scenario(demo_scenario_path())
    world = perceive_image_world(
        e6_shots.scene,
        camera,
        Arena(3.5, 3.5),
        reader=EmbeddedReader.from_pretrained(),
        retriever=Retriever(),
        background=e6_shots.empty,
    )
    assert 1 <= len(world.obstacles) <= len(scenario.obstacles) + 1
    for obstacle in scenario.obstacles:  # its centre inside a perceived footprint
        centre = np.array([[obstacle.x_m, obstacle.y_m]])
        assert min(o.signed_distance_m(centre)[0] for o in world.obstacles) <= 0.0, obstacle.name


@pytest.mark.parametrize("seed", [5, 11, 23])
def test_without_a_background_learned_footprints_find_the_obstacles_and_keep_the_floor_free(seed):
    """A photoreal shot alone (another floor, light and sensor per seed): the floor colour model takes texture
    and glare for obstacles, the learned footprints keep the bare floor free and find the obstacles (a thin
    pole on a strongly patterned floor may still be missed: docs/benchmarks.md, *Learned footprints*)."""
    scenario = load_scenario(demo_scenario_path())
    shots = render_ceiling_shots(scenario, straight_down_pinhole(CEILING), seed=seed)
    camera, _ = parse_camera_spec("pinhole:4.4,78", CEILING.width_px, CEILING.height_px, (3.5, 3.5))
    grid = np.stack(np.meshgrid(np.arange(0.1, 3.45, 0.05), np.arange(0.1, 3.45, 0.05)), axis=-1).reshape(
        -1, 2
    )
    bare = np.min([o.signed_distance_m(grid) for o in scenario.obstacles], axis=0) > 0.3
    false_share = {}
    for source in ("learned", "floor-colour"):
        world = perceive_image_world(
            shots.scene,
            camera,
            Arena(3.5, 3.5),
            MissionConfig(footprints=source),
            reader=EmbeddedReader.from_pretrained(),
            retriever=Retriever(),
        )
        covered = np.min([o.signed_distance_m(grid) for o in world.obstacles], axis=0) <= 0.0
        false_share[source] = float(np.mean(covered[bare]))
        if source == "learned":  # a perceived footprint within 0.1 m of its centre: 4 of the 5 at least
            gaps = {
                obstacle.name: min(
                    o.signed_distance_m(np.array([[obstacle.x_m, obstacle.y_m]]))[0] for o in world.obstacles
                )
                for obstacle in scenario.obstacles
            }
            assert sum(gap <= 0.1 for gap in gaps.values()) >= len(gaps) - 1, gaps
    # seeds 5 and 23: none of the bare floor; seed 11, a blue and tan checkerboard: 11 % against the colour
    # model's 100 %
    assert false_share["learned"] <= min(0.15, false_share["floor-colour"] / 5), false_share
