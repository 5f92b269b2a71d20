"""The FPV planner's seen-floor map, its waypoint rule in a dead end, goal handling and its latency knobs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from impedance_diffusion.errors import ConfigError
from impedance_diffusion.planning.diffusion.config import SamplerConfig
from impedance_diffusion.planning.diffusion.model import TopViewDiffusionModel
from impedance_diffusion.planning.diffusion.planner import DiffusionPlanner
from impedance_diffusion.planning.fpv import (
    FPVPlannerConfig,
    ScenarioViewSource,
    TwoStageFPVPlanner,
    fpv_leg_sampler,
)
from impedance_diffusion.planning.fpv.config import FPV_DDIM_STEPS
from impedance_diffusion.planning.fpv.floor_map import FloorMap
from impedance_diffusion.planning.fpv.waypoint import (
    choose_target,
    goal_reachable,
    goal_visible,
    leg_occupancy,
    view_floor,
)
from impedance_diffusion.planning.validity import ValidityConfig
from impedance_diffusion.world.fpv_camera import FPVCamera
from impedance_diffusion.world.scenario import Arena, Obstacle, Scenario

from ..conftest import TINY_MODEL_CONFIG as TINY


def _dead_end_scene() -> Scenario:
    """A wall across the straight line from start to goal, closed at the arena's edge (y = 0), open above."""
    wall = Obstacle(name="wall", kind="wall", x_m=2.0, y_m=0.9, length_m=0.2, width_m=1.8, height_m=2.6)
    return Scenario("dead-end", Arena(4.0, 3.5, 1.0), (wall,), (0.8, 0.8), (3.2, 0.8))


def _gap_scene() -> Scenario:
    """The goal seen between two posts close to the camera: visible, but the gap is too narrow in the view."""
    posts = (
        Obstacle(name="a", kind="cylinder", x_m=1.3, y_m=1.6, radius_m=0.12, height_m=2.0),
        Obstacle(name="b", kind="cylinder", x_m=1.3, y_m=1.9, radius_m=0.12, height_m=2.0),
    )
    return Scenario("gap", Arena(3.5, 3.5, 1.0), posts, (0.7, 1.75), (2.8, 1.75))


def _open_scene() -> Scenario:
    return Scenario("open", Arena(3.5, 3.5, 1.0), (), (0.7, 1.75), (2.8, 1.75))


def _view(scene: Scenario, point=None, facing=None):
    point = scene.start_m if point is None else point
    facing = scene.goal_m if facing is None else facing
    yaw = math.atan2(facing[1] - point[1], facing[0] - point[0])
    camera = FPVCamera((point[0], point[1], 1.0), yaw, 25.0, 90.0, 64, 64)
    return camera, ScenarioViewSource(scene).view(camera)


def _tiny(**sampler) -> DiffusionPlanner:
    model = TopViewDiffusionModel.from_config(TINY, seed=3)
    settings = {"scheduler": "ddim", "num_steps": 2, "num_candidates": 1, "max_batch_size": 4, **sampler}
    return DiffusionPlanner(model, SamplerConfig(**settings), validity=ValidityConfig(min_probability=0.0))


def test_the_map_of_a_view_marks_the_seen_wall_and_nothing_where_no_obstacle_stands():
    scene = _dead_end_scene()
    camera, view = _view(scene)
    floor = view_floor(camera, view)
    fmap = FloorMap(np.array(scene.start_m), np.array(scene.goal_m))
    fmap.add_view(camera, view, floor.floor)
    blocked = fmap.blocked()
    r, c, inside = fmap.cells(np.array([[2.0, 0.6], [2.0, 1.2], [1.2, 0.8], [1.5, 1.3]]))
    assert inside.all()
    assert blocked[r[0], c[0]] and blocked[r[1], c[1]]  # the wall's face, seen
    assert not blocked[r[2], c[2]] and not blocked[r[3], c[3]]  # open floor in front of it
    # every obstacle mark lies near a real obstacle or the arena's walls (hit points, not guesses)
    rows, cols = np.nonzero(fmap.obstacle)
    centres = fmap.origin_m + np.stack([cols, rows], axis=1) * fmap.config.cell_m
    inside_arena = (centres > 0.1).all(axis=1) & (centres < np.array([3.9, 3.4])).all(axis=1)
    assert scene.clearance_m(centres[inside_arena]).max() <= 0.1
    # the cost-to-go goes round the wall's open end: longer than the straight line through it
    start, goal = np.array(scene.start_m), np.array(scene.goal_m)
    assert fmap.cost_to_go_m(start[None], 0.2)[0] > np.hypot(*(goal - start)) + 0.5
    assert not fmap.goal_in_sight(start[None])[0]


def test_the_map_rule_heads_for_the_open_end_where_the_straight_rule_walks_into_the_dead_end():
    scene = _dead_end_scene()
    camera, view = _view(scene)
    goal = np.array(scene.goal_m)
    config = FPVPlannerConfig()
    floor = view_floor(camera, view)
    straight = choose_target(camera, view, goal, config, floor)
    fmap = FloorMap(np.array(scene.start_m), goal)
    fmap.add_view(camera, view, floor.floor)
    mapped = choose_target(camera, view, goal, config, floor, fmap)
    assert straight.rule == mapped.rule == "waypoint"
    assert straight.target_m[1] < 1.2  # at the wall's foot, on the line to the goal: a dead end
    assert mapped.target_m[1] > 1.5  # towards the wall's open end (it ends at y = 1.8)
    # the view reuse knob: a precomputed floor gives the same target as recomputing it
    again = choose_target(camera, view, goal, config)
    assert np.array_equal(again.target_m, straight.target_m)


def test_the_two_rules_on_the_dead_end_scene_end_to_end(one_thread):
    scene = _dead_end_scene()
    mapped = TwoStageFPVPlanner(_tiny(), FPVPlannerConfig(max_stages=6)).plan_scenario(scene)
    assert mapped.info["goal_reached"], mapped.failure_reason
    first = mapped.info["stages"][0]
    assert first["rule"] == "waypoint" and first["target_m"][1] > 1.5
    straight = TwoStageFPVPlanner(_tiny(), FPVPlannerConfig(max_stages=6, waypoint_cost="straight"))
    assert straight.plan_scenario(scene).info["stages"][0]["target_m"][1] < 1.2


def test_a_visible_goal_cut_off_in_the_view_is_not_the_leg_target_and_an_open_goal_is():
    config = FPVPlannerConfig()
    scene = _gap_scene()
    camera, view = _view(scene)
    goal = np.array(scene.goal_m)
    uv = goal_visible(camera, view, goal, config.edge_margin_px)
    assert uv is not None
    floor = view_floor(camera, view)
    assert not goal_reachable(camera, floor, goal, uv, config)
    assert choose_target(camera, view, goal, config, floor).rule == "waypoint"
    scene = _open_scene()
    camera, view = _view(scene)
    goal = np.array(scene.goal_m)
    floor = view_floor(camera, view)
    uv = goal_visible(camera, view, goal, config.edge_margin_px)
    assert goal_reachable(camera, floor, goal, uv, config)


def test_the_goal_disc_frees_floor_next_to_the_goal_but_never_a_non_floor_pixel():
    scene = _gap_scene()
    camera, view = _view(scene)
    floor = view_floor(camera, view)
    goal = np.array(scene.goal_m)
    plain = leg_occupancy(camera, floor, FPVPlannerConfig(goal_free_m=0.0), goal)
    freed = leg_occupancy(camera, floor, FPVPlannerConfig(goal_free_m=0.5), goal)
    assert freed.sum() < plain.sum()  # floor near an edge close to the goal is freed ...
    assert freed[~floor.floor].all()  # ... and everything off the floor stays blocked
    near = np.hypot(*(floor.floor_m - goal).transpose(2, 0, 1)) < 0.5
    assert np.array_equal(freed[~near], plain[~near])  # nothing else changes


def test_fpv_leg_sampler_defaults_and_what_the_caller_chose():
    ckpt = SamplerConfig(scheduler="ddim", num_steps=10, num_candidates=2)
    legs = fpv_leg_sampler(ckpt)
    assert (legs.num_steps, legs.num_candidates, legs.seed) == (FPV_DDIM_STEPS, 1, ckpt.seed)
    assert fpv_leg_sampler(ckpt, steps_given=True, candidates_given=True) == ckpt
    assert fpv_leg_sampler(SamplerConfig(scheduler="ddim", num_steps=2)).num_steps == 2  # never more steps
    ddpm = SamplerConfig(scheduler="ddpm", num_steps=100, num_candidates=2)
    assert fpv_leg_sampler(ddpm).num_steps == 100


def test_fewer_first_round_candidates_keep_the_first_candidate(one_thread):
    """Candidate j is seeded by (seed, query, j): a first round of 1 samples exactly candidate 0 of a round
    of 2, so a leg whose first candidate is valid is the same plan at either setting (when it is selected)."""
    scene = _open_scene()
    camera, view = _view(scene)
    goal = np.array(scene.goal_m)
    config = FPVPlannerConfig()
    target = choose_target(camera, view, goal, config)
    occ = leg_occupancy(camera, view_floor(camera, view), config, goal)
    start = ((63) / 2, 63.0)
    one = _tiny(num_candidates=1).plan(view.image, start, tuple(target.target_px), occupancy=occ)
    two = _tiny(num_candidates=2).plan(view.image, start, tuple(target.target_px), occupancy=occ)
    assert one.info["query_key"] == two.info["query_key"]
    if two.info["selected_candidate"] == 0:
        assert np.allclose(one.path_px, two.path_px)
    assert one.info["candidate_scores"][0] == pytest.approx(two.info["candidate_scores"][0])


def test_planner_config_rejects_unknown_rules_and_turns():
    with pytest.raises(ConfigError, match="waypoint_cost"):
        FPVPlannerConfig(waypoint_cost="nearest")
    with pytest.raises(ConfigError, match="look_around_deg"):
        FPVPlannerConfig(look_around_deg=(270.0,))
    assert FPVPlannerConfig(look_around_deg=()).look_around_deg == ()
