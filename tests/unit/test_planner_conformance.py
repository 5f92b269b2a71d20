"""One behavioural suite for every Planner: A* on an image's occupancy, the A* policy and the shipped diffusion planner.

Each planner plans once on a simple rendered scene (one big disc between start and goal) and the plan is
checked for what the seam promises: it starts at the start, ends at the goal, stays inside the image, goes
around the obstacle and says which planner made it and how long it took.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import numpy as np
import pytest

from impedance_diffusion.assets import TOPVIEW_CHECKPOINT
from impedance_diffusion.errors import ImpedanceDiffusionError
from impedance_diffusion.planning.astar import AStarPlanner
from impedance_diffusion.planning.base import Plan
from impedance_diffusion.planning.diffusion.config import SamplerConfig
from impedance_diffusion.planning.diffusion.planner import DiffusionPlanner
from impedance_diffusion.planning.scenario_planning import ScenarioAStarPlanner, floor_occupancy
from impedance_diffusion.world.camera import OrthoTopCamera
from impedance_diffusion.world.polyline import resample_by_spacing
from impedance_diffusion.world.render import render_topview
from impedance_diffusion.world.scenario import Arena, Obstacle, Scenario

SIZE_PX = 64
RADIUS_M = 0.45
SCENE = Scenario(
    name="one_disc",
    arena=Arena(3.5, 3.5),
    obstacles=(Obstacle("disc", "cylinder", 1.75, 1.75, radius_m=RADIUS_M, height_m=2.0),),
    start_m=(0.45, 1.75),
    goal_m=(3.05, 1.75),
)
CAMERA = OrthoTopCamera(3.5, 3.5, SIZE_PX, SIZE_PX)
PX_M = 3.5 / SIZE_PX

PLANNERS: dict[str, Callable[[], object]] = {
    "astar-image": lambda: AStarPlanner(occupancy_fn=partial(floor_occupancy, tolerance=24)),
    "astar-policy": ScenarioAStarPlanner,
    "diffusion-shipped": lambda: DiffusionPlanner.from_pretrained(
        TOPVIEW_CHECKPOINT, sampler=SamplerConfig(num_steps=4, num_candidates=2)
    ),
}


def _ends_px() -> tuple[tuple[float, float], tuple[float, float]]:
    """Start and goal at the centres of their pixels (an exact grid planner can hit them exactly)."""
    start, goal = np.rint(CAMERA.metres_to_pixels(np.array([SCENE.start_m, SCENE.goal_m])))
    return (float(start[0]), float(start[1])), (float(goal[0]), float(goal[1]))


@pytest.fixture(scope="module", params=sorted(PLANNERS))
def case(request, one_thread):
    planner = PLANNERS[request.param]()
    image = render_topview(SCENE, CAMERA)
    start, goal = _ends_px()
    return planner, planner.plan(image, start, goal)


def test_plan_runs_from_the_start_to_the_goal(case):
    _, plan = case
    start, goal = _ends_px()
    assert type(plan) is Plan
    path = np.asarray(plan.path_px)
    assert path.ndim == 2 and path.shape[1] == 2 and len(path) >= 2 and np.isfinite(path).all()
    np.testing.assert_allclose(path[0], start, atol=1e-6)
    np.testing.assert_allclose(path[-1], goal, atol=1e-6)


def test_path_stays_inside_the_image(case):
    _, plan = case
    path = np.asarray(plan.path_px)
    assert (path >= -0.5).all() and (path <= SIZE_PX - 0.5).all()


def test_path_goes_around_the_obstacle(case):
    _, plan = case
    dense_px = resample_by_spacing(np.asarray(plan.path_px), 0.25)  # segments count, not just waypoints
    clearance_m = SCENE.clearance_m(CAMERA.pixels_to_metres(dense_px))
    assert clearance_m.min() > -PX_M, f"path enters the disc by {-clearance_m.min():.3f} m"
    straight_px = np.hypot(*np.subtract(*_ends_px()))
    assert np.sum(np.hypot(*np.diff(dense_px, axis=0).T)) > straight_px  # a detour, not the blocked line


def test_plan_names_its_planner_and_its_time(case):
    planner, plan = case
    assert isinstance(planner.name, str) and planner.name and plan.planner == planner.name
    assert np.isfinite(plan.inference_ms) and plan.inference_ms > 0.0
    assert 0.0 <= plan.confidence <= 1.0
    assert plan.path_m is None or np.shape(plan.path_m) == np.shape(plan.path_px)


@pytest.mark.parametrize(
    ("start", "goal"),
    [
        ((-3.0, 31.0), (56.0, 31.0)),
        ((8.0, 31.0), (SIZE_PX + 2.0, 31.0)),
        ((8.0, -1.0), (56.0, 31.0)),
        ((8.0, 31.0), (56.0, SIZE_PX - 0.4)),
    ],
    ids=["start-left", "goal-right", "start-above", "goal-below"],
)
def test_point_outside_the_image_is_a_one_line_error(case, start, goal):
    planner, _ = case
    with pytest.raises(ImpedanceDiffusionError) as info:
        planner.plan(render_topview(SCENE, CAMERA), start, goal)
    message = str(info.value)
    assert message.strip() and "\n" not in message
