"""Flight pictures (GIF timing and size, colours of the rendered scene), the planner overlay's metre axes, and the
campaign's human-speed sweep."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from impedance_diffusion.cli.fly import parse_human_speeds
from impedance_diffusion.errors import ConfigError
from impedance_diffusion.evaluation.campaign import (
    CampaignConfig,
    run_campaign,
    walking_humans,
    with_human_speed,
)
from impedance_diffusion.flight import plots
from impedance_diffusion.flight.loop import FlightConfig, fly
from impedance_diffusion.planning.base import Plan
from impedance_diffusion.planning.outputs import AXIS_MARGINS_PX, _pixel_to_metre_map, overlay_image
from impedance_diffusion.planning.scenario_planning import ScenarioAStarPlanner
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.world.palette import CLASS_COLOURS_RGB
from impedance_diffusion.world.scenario import Arena, Motion, Obstacle, Scenario
from impedance_diffusion.world.scenario_io import save_scenario

QUIET = FlightConfig(write_plots=False, write_animation=False, max_time_s=30.0)


def walker_scenario(speed_m_s: float = 0.35) -> Scenario:
    walker = Obstacle(
        "walker",
        "human",
        1.8,
        0.4,
        radius_m=0.25,
        height_m=1.75,
        motion=Motion(((1.8, 3.1),), speed_m_s, loop=False),
    )
    pole = Obstacle("pole", "cylinder", 2.6, 2.8, radius_m=0.1, height_m=2.0, color_rgb=(10, 200, 30))
    return Scenario("walk", Arena(3.5, 3.5, 1.0), (walker, pole), (0.6, 1.75), (2.9, 1.75))


@pytest.fixture(scope="module")
def walk_flight():
    sc = walker_scenario()
    path = np.array([sc.start_m, sc.goal_m])
    return sc, path, fly(sc, path, default_parameter_table(), QUIET)


@pytest.mark.parametrize("fps", [10, 12, 25])
def test_gif_frames_last_one_over_fps_and_the_picture_is_large(tmp_path, walk_flight, fps):
    sc, path, result = walk_flight
    out = plots.write_animation(result.log, sc, path, tmp_path / "flight.gif", max_frames=6, fps=fps)
    with Image.open(out) as gif:
        assert gif.size[0] >= 480 and gif.size[1] >= 480
        assert gif.n_frames == 6
        delays = []
        for k in range(gif.n_frames):
            gif.seek(k)
            delays.append(gif.info["duration"])
    assert delays == [plots.gif_frame_ms(fps)] * 6
    assert abs(plots.gif_frame_ms(fps) - 1000 / fps) <= 5  # GIF stores hundredths of a second
    assert plots.gif_frame_ms(10) == 100


def test_top_view_draws_obstacles_in_the_scene_colours(tmp_path, walk_flight):
    sc, path, result = walk_flight
    walker, pole = sc.obstacles
    assert plots.obstacle_colour(pole) == pytest.approx((10 / 255, 200 / 255, 30 / 255))
    assert plots.obstacle_colour(walker) == pytest.approx(
        tuple(c / 255 for c in CLASS_COLOURS_RGB["human"][0])
    )
    out = plots.plot_top_view(result.log, sc, path, tmp_path / "top.png")
    pixels = np.asarray(Image.open(out).convert("RGB")).reshape(-1, 3).astype(int)
    drawn = (
        0.7 * np.array([10, 200, 30]) + 0.3 * 255
    )  # the pole's own colour at the footprints' alpha on white
    near_pole = np.abs(pixels - drawn).sum(axis=1) < 30
    assert near_pole.sum() > 20


def test_overlay_has_metre_axes_fitted_to_the_plan():
    image = np.full((20, 20, 3), 200, np.uint8)
    px = np.array([[2.0, 17.0], [10.0, 10.0], [17.0, 2.0]])
    metres = np.stack([(px[:, 0] + 0.5) * 0.1, 2.0 - (px[:, 1] + 0.5) * 0.1], axis=1)  # 0.1 m per pixel
    plan = Plan(path_px=px, path_m=metres, planner="test", inference_ms=0.0)
    ax, bx, ay, by = _pixel_to_metre_map(plan)
    assert (ax, bx, ay, by) == pytest.approx((0.1, 0.05, -0.1, 1.95))
    picture = overlay_image(image, plan)
    left, top, right, bottom = AXIS_MARGINS_PX
    bare = overlay_image(image, plan, axes=False)
    assert picture.size == (bare.size[0] + left + right, bare.size[1] + top + bottom)
    assert bare.size[0] >= 512
    no_metres = Plan(path_px=px, path_m=None, planner="test", inference_ms=0.0)
    assert _pixel_to_metre_map(no_metres) is None and overlay_image(image, no_metres).size == picture.size


def test_with_human_speed_sets_every_walker_to_the_absolute_speed():
    sc = walker_scenario(0.35)
    fast = with_human_speed(sc, 1.4)
    assert walking_humans(fast) == ["walker"]
    assert fast.obstacles[0].motion.speed_m_s == 1.4 and fast.obstacles[1] == sc.obstacles[1]
    assert fast.name == "walk_human1.4m_s"
    legged = Obstacle(
        "w", "human", 1.0, 1.0, radius_m=0.25, motion=Motion(((1.0, 2.0),), 0.5, True, (0.5, 0.25))
    )
    scaled = with_human_speed(Scenario("l", Arena(), (legged,), (0.3, 0.3), (3.0, 3.0)), 1.0)
    assert scaled.obstacles[0].motion.leg_speeds_m_s == pytest.approx((1.0, 0.5))  # ratios kept
    assert parse_human_speeds("0.35,0.7,1.0,1.4") == (0.35, 0.7, 1.0, 1.4)
    for bad in ("0.35,fast", "0", "-1", "9"):
        with pytest.raises(ConfigError, match="--human-speed"):
            parse_human_speeds(bad)


def test_campaign_human_speed_sweep_flies_the_walker_at_each_speed(tmp_path):
    save_scenario(walker_scenario(0.35), tmp_path / "walk.yaml")
    config = CampaignConfig(
        flight=FlightConfig(max_time_s=30.0, write_plots=False, write_animation=False),
        human_speeds_m_s=(0.7, 1.4),
        write_flights="first",
    )
    summary = run_campaign(
        tmp_path / "walk.yaml", 1, ScenarioAStarPlanner(), tmp_path / "out", config=config, progress=False
    )
    assert [r["human_speed_m_s"] for r in summary["per_run"]] == [0.7, 1.4]
    assert set(summary["success_rate_by_human_speed"]) == {"0.7", "1.4"}
    for key in ("formation_error_open_rms_m", "drone_contacts", "yields", "replans", "failed_drone_reasons"):
        assert key in summary
    for speed in (0.7, 1.4):
        folder = tmp_path / "out" / "flights" / f"walk_human{speed:g}m_s" / "run0"
        rows = np.loadtxt(folder / "trajectory.csv", delimiter=",", skiprows=1)
        header = (folder / "trajectory.csv").read_text().splitlines()[0].split(",")
        t, y = rows[:, 0], rows[:, header.index("walker_y_m")]
        walking = (y > 0.45) & (y < 3.05)  # between the walker's start and its stop
        speed_flown = np.polyfit(t[walking], y[walking], 1)[0]
        assert speed_flown == pytest.approx(speed, rel=0.05)
        assert json.loads((folder / "metrics.json").read_text())["scenario"] == f"walk_human{speed:g}m_s"
