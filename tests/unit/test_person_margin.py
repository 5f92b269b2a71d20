"""The global plan keeps a person's margin: validity and the A* policy inflate people, not hard obstacles."""

from __future__ import annotations

import numpy as np
import pytest

from impedance_diffusion.errors import ConfigError
from impedance_diffusion.planning.person_margin import (
    DRONE_RADIUS_M,
    person_clearance_m,
    person_plan_margin_m,
)
from impedance_diffusion.planning.scenario_planning import (
    AStarPolicyConfig,
    ScenarioAStarPlanner,
    plan_on_scenario,
    scenario_camera,
)
from impedance_diffusion.planning.validity import (
    ValidityConfig,
    judge,
    occupancy_estimate,
    occupancy_estimates,
)
from impedance_diffusion.retrieval.database import default_parameter_table, load_database
from impedance_diffusion.world.polyline import resample_by_spacing
from impedance_diffusion.world.render import occupancy_grid
from impedance_diffusion.world.scenario import Arena, Obstacle, Scenario, SwarmSettings

CENTRE_M = (1.75, 1.75)
RADIUS_M = 0.25
PERSON_PLAN_MARGIN_M = person_plan_margin_m()


def _scene(kind: str) -> Scenario:
    extra = {"height_m": 1.75 if kind == "human" else 2.0}
    blocker = Obstacle("blocker", kind, *CENTRE_M, radius_m=RADIUS_M, **extra)
    return Scenario(kind, Arena(3.5, 3.5, 1.0), (blocker,), (0.5, 1.75), (3.0, 1.75), SwarmSettings(0))


def _passing_path_px(scenario: Scenario, size_px: int, gap_m: float) -> np.ndarray:
    """A straight path past the blocker whose closest approach to its surface is ``gap_m``."""
    y = CENTRE_M[1] + RADIUS_M + gap_m
    path_m = np.array([[0.5, y], [3.0, y]])
    return scenario_camera(scenario, size_px).metres_to_pixels(path_m)


def test_the_margin_is_table_i_person_clearance_plus_the_drone_radius() -> None:
    table = default_parameter_table()
    assert person_clearance_m() == table.for_class("human").min_clearance_m == 0.30
    assert table.for_class("cylinder").min_clearance_m is None
    assert table.conservative.min_clearance_m == 0.30  # an unknown obstacle may be a person
    assert pytest.approx(person_clearance_m() + DRONE_RADIUS_M) == PERSON_PLAN_MARGIN_M


def test_a_database_min_clearance_is_validated(tmp_path) -> None:
    import yaml

    from impedance_diffusion.retrieval.database import default_database_path

    data = yaml.safe_load(default_database_path().read_text())
    data["classes"][-1]["min_clearance_m"] = -0.3
    bad = tmp_path / "db.yaml"
    bad.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"db\.yaml.*classes\[\d+\]\.min_clearance_m.*-0\.3"):
        load_database(bad, extend=False)


def test_the_default_estimate_keeps_the_person_margin() -> None:
    person = _scene("human")
    camera = scenario_camera(person, 64)
    with_margin, route = occupancy_estimates(person, camera)
    np.testing.assert_array_equal(occupancy_estimate(person, camera), with_margin)
    np.testing.assert_array_equal(
        occupancy_estimate(person, camera, person_margin_m=PERSON_PLAN_MARGIN_M), with_margin
    )
    np.testing.assert_array_equal(occupancy_estimate(person, camera, person_margin_m=0.0), route)
    assert with_margin.sum() > route.sum()
    assert occupancy_estimates(_scene("cylinder"), camera)[1] is None  # nobody to keep a margin from


@pytest.mark.parametrize("size_px", [64, 96])
def test_a_plan_grazing_a_standing_person_is_invalid_and_past_a_pole_it_is_not(size_px: int) -> None:
    person, pole = _scene("human"), _scene("cylinder")
    cfg = ValidityConfig()
    for gap_m in (0.1, 0.2):
        path = _passing_path_px(person, size_px, gap_m)
        camera = scenario_camera(person, size_px)
        verdict = judge(path, 1.0, occupancy_estimate(person, camera), cfg)
        assert not verdict.valid and verdict.collides, gap_m
    path = _passing_path_px(pole, size_px, 0.2)
    pole_camera = scenario_camera(pole, size_px)
    assert judge(path, 1.0, occupancy_estimate(pole, pole_camera), cfg).valid
    far = _passing_path_px(person, size_px, PERSON_PLAN_MARGIN_M + 0.1)
    camera = scenario_camera(person, size_px)
    assert judge(far, 1.0, occupancy_estimate(person, camera), cfg).valid


def test_hard_obstacles_keep_their_inflation() -> None:
    pole = _scene("cylinder")
    camera = scenario_camera(pole, 96)
    np.testing.assert_array_equal(
        occupancy_grid(pole, camera, 0.1, person_margin_m=PERSON_PLAN_MARGIN_M),
        occupancy_grid(pole, camera, 0.1),
    )
    person = _scene("human")
    assert (
        occupancy_grid(person, camera, 0.1, person_margin_m=PERSON_PLAN_MARGIN_M).sum()
        > occupancy_grid(person, camera, 0.1).sum()
    )


def _closest_surface_m(scenario: Scenario, path_m: np.ndarray) -> float:
    dense = resample_by_spacing(path_m, 0.005)
    return float(np.min(scenario.clearance_m(dense)))


def test_the_astar_policy_keeps_the_person_margin_at_every_inflation() -> None:
    tight = ScenarioAStarPlanner(AStarPolicyConfig(inflations_m=(0.1,)))
    person_gap = _closest_surface_m(_scene("human"), plan_on_scenario(tight, _scene("human")).path_m)
    pole_gap = _closest_surface_m(_scene("cylinder"), plan_on_scenario(tight, _scene("cylinder")).path_m)
    pixel_m = 3.5 / tight.image_size_px
    assert person_gap >= PERSON_PLAN_MARGIN_M - 0.25 * pixel_m
    assert pole_gap < PERSON_PLAN_MARGIN_M - 0.1  # the pole is passed as closely as before


def test_a_person_margin_below_the_clearance_is_refused() -> None:
    with pytest.raises(ConfigError, match="person_margin_m"):
        AStarPolicyConfig(person_margin_m=0.2)


def test_an_unrecognised_obstacle_keeps_the_person_margin_in_the_plan_as_in_flight() -> None:
    """An ``unknown`` obstacle may be a person, and the controller flies past it with the soft, most cautious
    set: the plan keeps the person margin from it too, where a box of a known class keeps its inflation."""
    table = default_parameter_table()
    assert table.conservative.soft  # the controller's view of an unknown obstacle
    box = {"length_m": 2 * RADIUS_M, "width_m": 2 * RADIUS_M, "height_m": 0.8}
    scenes = {
        kind: Scenario(
            kind,
            Arena(3.5, 3.5, 1.0),
            (Obstacle("blocker", kind, *CENTRE_M, **box),),
            (0.5, 1.75),
            (3.0, 1.75),
            SwarmSettings(0),
        )
        for kind in ("unknown", "trolley")
    }
    tight = ScenarioAStarPlanner(AStarPolicyConfig(inflations_m=(0.1,)))
    gaps = {k: _closest_surface_m(s, plan_on_scenario(tight, s).path_m) for k, s in scenes.items()}
    assert gaps["unknown"] >= PERSON_PLAN_MARGIN_M - 0.25 * 3.5 / tight.image_size_px
    assert gaps["trolley"] < PERSON_PLAN_MARGIN_M - 0.1
    path = _passing_path_px(scenes["unknown"], 96, 0.2)
    camera = scenario_camera(scenes["unknown"], 96)
    assert not judge(path, 1.0, occupancy_estimate(scenes["unknown"], camera), ValidityConfig()).valid
    assert judge(path, 1.0, occupancy_estimate(scenes["trolley"], camera), ValidityConfig()).valid
