"""The shipped diffusion checkpoint: loads, plans the paper's scenarios around obstacles, CLI inputs and errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from PIL import Image

from impedance_diffusion.assets import TOPVIEW_CHECKPOINT
from impedance_diffusion.cli.main import main
from impedance_diffusion.planning.diffusion.planner import DiffusionPlanner
from impedance_diffusion.planning.metrics import compute_path_metrics
from impedance_diffusion.planning.scenario_planning import plan_on_scenario, reference_plan
from impedance_diffusion.world.camera import OrthoTopCamera
from impedance_diffusion.world.render import render_topview
from impedance_diffusion.world.scenario_io import load_scenario

from ..conftest import PAPER_SCENARIOS


@pytest.fixture(scope="module")
def planner() -> DiffusionPlanner:
    torch.set_num_threads(2)
    return DiffusionPlanner.from_pretrained(TOPVIEW_CHECKPOINT)


def test_checkpoint_is_small_and_safetensors_only():
    files = sorted(p.relative_to(TOPVIEW_CHECKPOINT).as_posix() for p in TOPVIEW_CHECKPOINT.rglob("*"))
    assert files == ["config.json", "unet", "unet/config.json", "unet/diffusion_pytorch_model.safetensors"]
    assert (TOPVIEW_CHECKPOINT / "unet" / "diffusion_pytorch_model.safetensors").stat().st_size < 25 * 2**20


@pytest.mark.parametrize("name", ["e1_a", "e5_b", "e6_a", "e4_c"])
def test_plans_go_around_obstacles(planner, name):
    scenario = load_scenario(PAPER_SCENARIOS / f"{name}.yaml")
    plan = plan_on_scenario(planner, scenario)
    metrics = compute_path_metrics(
        plan.path_m, scenario.goal_m, scenario.clearance_fn(), reference_plan(scenario).path_m
    )
    assert metrics.goal_error_m < 1e-9
    assert metrics.collision_ratio <= 0.10
    assert scenario.clearance_m(plan.path_m).min() > 0.0  # never inside an obstacle
    # the reference passes people at 0.10 m like every obstacle; the plan keeps a person's 0.35 m margin
    longest = 1.30 if any(o.is_soft for o in scenario.obstacles) else 1.15
    assert 0.85 <= metrics.length_ratio_astar <= longest
    assert 0.0 < plan.confidence <= 1.0


def test_the_demo_scene_plans_a_valid_path_that_keeps_the_person_margin(planner):
    """E6_A (four poles round a standing person, the demo's scene): with the person margin on by default, the
    diffusion planner's own plan is valid and keeps the margin; judged on the margin alone (no repair) every
    plan it calls valid keeps it too, and the A* fallback keeps it."""
    from impedance_diffusion.planning.person_margin import person_plan_margin_m
    from impedance_diffusion.planning.scenario_planning import planner_view, start_goal_px
    from impedance_diffusion.planning.validity import ValidityConfig, occupancy_estimates, plan_with_occupancy
    from impedance_diffusion.world.geometry import union_signed_distance_m
    from impedance_diffusion.world.polyline import resample_by_spacing

    margin_m = person_plan_margin_m()
    scenario = load_scenario(PAPER_SCENARIOS / "e6_a.yaml")
    people = tuple(p for o in scenario.obstacles if o.is_soft for p in o.footprint(0.0))

    def person_gap_m(path_m) -> float:
        return float(union_signed_distance_m(people, resample_by_spacing(np.asarray(path_m), 0.005)).min())

    plan = plan_on_scenario(planner, scenario)
    assert plan.valid and plan.planner == "diffusion" and not plan.info.get("fallback")
    assert person_gap_m(plan.path_m) >= margin_m - 0.01
    image, camera = planner_view(planner, scenario)
    start_px, goal_px = (tuple(p) for p in start_goal_px(scenario, camera))
    occupancy, _ = occupancy_estimates(scenario, camera)
    unrepaired = plan_with_occupancy(planner, image, start_px, goal_px, occupancy)
    assert not unrepaired.valid or person_gap_m(camera.pixels_to_metres(unrepaired.path_px)) >= margin_m - 0.01
    default = planner.validity
    planner.validity = ValidityConfig(fallback="astar", max_candidates=2)
    try:
        fallback = plan_with_occupancy(planner, image, start_px, goal_px, occupancy)
    finally:
        planner.validity = default
    assert fallback.valid or fallback.planner == "astar"
    assert person_gap_m(camera.pixels_to_metres(fallback.path_px)) >= margin_m - 0.01


def test_same_seed_same_plan(planner):
    scenario = load_scenario(PAPER_SCENARIOS / "e3_a.yaml")
    a, b = plan_on_scenario(planner, scenario), plan_on_scenario(planner, scenario)
    assert np.array_equal(a.path_px, b.path_px)


def test_cli_plans_an_rgba_or_16_bit_image_of_any_size(tmp_path):
    scenario = load_scenario(PAPER_SCENARIOS / "e6_a.yaml")
    rgb = render_topview(scenario, OrthoTopCamera(3.5, 3.5, 200, 200))
    rgba = tmp_path / "scene.png"
    Image.fromarray(np.dstack([rgb, np.full(rgb.shape[:2], 255, np.uint8)])).save(rgba)
    grey16 = tmp_path / "grey16.png"
    Image.fromarray((rgb.mean(axis=2) * 257).astype(np.uint16)).save(grey16)
    start, goal = OrthoTopCamera(3.5, 3.5, 200, 200).metres_to_pixels(
        np.array([scenario.start_m, scenario.goal_m])
    )
    for image in (rgba, grey16):
        out = tmp_path / image.stem
        args = [
            "plan",
            "--image",
            str(image),
            "--start",
            f"{start[0]},{start[1]}",
            "--goal",
            f"{goal[0]},{goal[1]}",
            "--planner",
            "diffusion",
            "--camera",
            "ortho:3.5,3.5",
            "--candidates",
            "1",
            "--out",
            str(out),
        ]
        assert main(args) == 0
        summary = json.loads((out / "plan.json").read_text())
        assert (
            summary["num_steps"] == 4  # the checkpoint's first round; its retries take 10
            and summary["retry_num_steps"] == 10
            and summary["num_candidates"] == 1
            and 0 < summary["confidence"] <= 1
        )
        rows = (out / "path.csv").read_text().splitlines()[1:]
        last = [float(v) for v in rows[-1].split(",")[:2]]
        assert np.allclose(last, scenario.goal_m, atol=0.01)
        assert Image.open(out / "overlay.png").size[0] >= 512


def test_cli_errors_are_one_line(tmp_path, capsys):
    image = tmp_path / "x.png"
    Image.new("RGB", (64, 64), (230, 230, 230)).save(image)
    base = ["plan", "--image", str(image), "--planner", "diffusion", "--out", str(tmp_path / "o")]
    assert main([*base, "--start", "1,1", "--goal", "70,5"]) == 2
    assert "goal" in capsys.readouterr().err
    assert main([*base, "--start", "1,1", "--goal", "5,5", "--checkpoint", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "checkpoint folder does not exist" in err
    (tmp_path / "broken.png").write_bytes(b"not a png")
    assert (
        main(
            [
                "plan",
                "--image",
                str(tmp_path / "broken.png"),
                "--start",
                "1,1",
                "--goal",
                "5,5",
                "--planner",
                "diffusion",
                "--out",
                str(tmp_path / "o"),
            ]
        )
        == 2
    )
    assert "not a readable image" in capsys.readouterr().err


def test_cli_steps_and_scheduler_overrides_apply_to_every_round():
    import argparse

    from impedance_diffusion.cli.common import diffusion_sampler

    def args(**given):
        base = {"checkpoint": TOPVIEW_CHECKPOINT, "sampler_seed": None, "scheduler": None, "steps": None}
        return argparse.Namespace(**{**base, "candidates": None, **given})

    shipped = diffusion_sampler(args())
    assert (shipped.num_steps, shipped.for_retries().num_steps) == (4, 10)
    steps = diffusion_sampler(args(steps=6))
    assert (steps.num_steps, steps.for_retries().num_steps) == (6, 6)
    ddpm = diffusion_sampler(args(scheduler="ddpm"))
    assert (ddpm.num_steps, ddpm.for_retries().num_steps) == (100, 100)


def _hausdorff_m(a: np.ndarray, b: np.ndarray) -> float:
    from impedance_diffusion.world.polyline import distance_to_polyline, resample_by_spacing

    a, b = resample_by_spacing(a, 0.01), resample_by_spacing(b, 0.01)
    return float(max(distance_to_polyline(a, b).max(), distance_to_polyline(b, a).max()))


@pytest.mark.parametrize("name", ["e1_a", "e6_a"])
def test_the_plan_does_not_depend_on_the_image_resolution(planner, name):
    from impedance_diffusion.planning.validity import occupancy_estimate, plan_with_occupancy
    from impedance_diffusion.world.cameras import parse_camera_spec
    from impedance_diffusion.world.polyline import polyline_length
    from impedance_diffusion.world.rectify import rectify_to_topview

    scenario = load_scenario(PAPER_SCENARIOS / f"{name}.yaml")
    arena_m = (scenario.arena.width_m, scenario.arena.height_m)
    paths, verdicts = [], []
    for width_px, height_px in ((1280, 720), (1920, 1080)):  # one ceiling camera, two image sizes
        camera, _ = parse_camera_spec("pinhole:3.0,110", width_px, height_px, arena_m)
        view = rectify_to_topview(render_topview(scenario, camera), camera, arena_m, planner.image_size_px)
        start, goal = view.camera.metres_to_pixels(np.array([scenario.start_m, scenario.goal_m]))
        occupancy = occupancy_estimate(scenario, view.camera)
        plan = plan_with_occupancy(planner, view.image, tuple(start), tuple(goal), occupancy)
        paths.append(view.camera.pixels_to_metres(plan.path_px))
        verdicts.append((plan.valid, plan.planner))
    pixel_m = max(arena_m) / planner.image_size_px
    assert verdicts[0] == verdicts[1]
    assert abs(polyline_length(paths[0]) - polyline_length(paths[1])) <= pixel_m
    assert _hausdorff_m(paths[0], paths[1]) <= pixel_m
