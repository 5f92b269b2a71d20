"""Many followers at the goal: free slots, joint assignment, reassignment, and the slot the success rule uses."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from impedance_diffusion.control.apf import APFConfig
from impedance_diffusion.control.clearances import Clearances
from impedance_diffusion.control.controller import ControllerConfig
from impedance_diffusion.control.drone import DroneModel
from impedance_diffusion.control.followers.slot_assignment import (
    LEADER_CLEARANCE_M,
    SPACING_M,
    SlotAssignment,
    SlotAssignmentConfig,
    SlotGrid,
    assign_slots,
    free_slots,
    rest_deflection_m,
)
from impedance_diffusion.control.formation import formation_offsets_m
from impedance_diffusion.control.shaping import ShapingConfig
from impedance_diffusion.errors import ConfigError
from impedance_diffusion.evaluation.campaign import CampaignConfig, load_campaign_entries
from impedance_diffusion.flight.loop import FlightConfig, fly
from impedance_diffusion.flight.metrics import slot_errors_m
from impedance_diffusion.planning.scenario_planning import ScenarioAStarPlanner, plan_on_scenario
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.world.obstacle_field import ObstacleField
from impedance_diffusion.world.scenario import Arena, Obstacle, Scenario, SwarmSettings

from ....conftest import PAPER_SCENARIOS

ARENA = Arena(3.5, 3.5, 1.0)
GOAL = np.array([2.8, 1.75])
QUIET = FlightConfig(write_plots=False, write_animation=False, max_time_s=40.0)


def grid_for(*obstacles: Obstacle) -> tuple[ObstacleField, SlotGrid]:
    field_ = ObstacleField(tuple(obstacles))
    return field_, SlotGrid(field_, field_.base_xy_m, ARENA, 0.025)


def test_config_names_the_bad_field():
    with pytest.raises(ConfigError, match="reassign_s"):
        SlotAssignmentConfig(reassign_s=-0.1)
    with pytest.raises(ConfigError, match="slot_m"):
        Clearances(slot_m=-0.1)


def test_a_slot_inside_a_poles_clearance_band_moves_to_the_nearest_free_spot_and_the_others_stay():
    cfg = Clearances()
    pole = Obstacle("pole", "cylinder", 3.30, 1.75, radius_m=0.1)
    field_, grid = grid_for(pole)
    wanted = np.array([[3.30, 2.10], [3.30, 1.82], [2.80, 1.25]])  # the second lies inside the pole
    slots = free_slots(wanted, GOAL, grid, cfg)
    np.testing.assert_allclose(slots[[0, 2]], wanted[[0, 2]])  # free slots are kept where they are
    moved = slots[1]
    assert field_.query(moved[None])[0].min() >= cfg.slot_m - 1e-9
    assert np.hypot(*(moved - GOAL)) >= LEADER_CLEARANCE_M
    for other in slots[[0, 2]]:
        assert np.hypot(*(moved - other)) >= SPACING_M - 1e-9
    # nearest: no free grid point lies much closer to where it was wanted
    assert np.hypot(*(moved - wanted[1])) < 0.45


def test_slots_on_top_of_each_other_or_the_leader_are_spread_out():
    _, grid = grid_for()
    wanted = np.array([[3.3, 1.75], [3.3, 1.80], GOAL + [0.1, 0.0]])
    slots = free_slots(wanted, GOAL, grid)
    gaps = np.linalg.norm(slots[:, None] - slots[None], axis=2)[np.triu_indices(3, 1)]
    assert gaps.min() >= SPACING_M - 1e-9
    assert np.hypot(*(slots - GOAL).T).min() >= LEADER_CLEARANCE_M - 1e-9


def test_joint_assignment_gives_each_follower_the_slot_on_its_own_side():
    _, grid = grid_for()
    slots = np.array([[2.8, 2.3], [2.8, 1.2]])  # north, south
    followers = np.array([[2.0, 1.0], [2.0, 2.5]])  # follower 0 is south, follower 1 north
    np.testing.assert_array_equal(assign_slots(followers, slots, grid), [1, 0])


def test_assignment_uses_path_lengths_around_a_wall_of_an_obstacle():
    # A long trolley separates follower 0 from the slot straight ahead of it; the other slot is a short way off.
    trolley = Obstacle("trolley", "trolley", 1.75, 1.75, length_m=2.4, width_m=0.3, yaw_rad=np.pi / 2)
    _, grid = grid_for(trolley)
    followers = np.array([[1.35, 1.75], [2.7, 2.8]])
    slots = np.array([[2.15, 1.75], [1.35, 2.9]])
    # straight-line distances would give follower 0 the slot 0.8 m across the trolley
    np.testing.assert_array_equal(assign_slots(followers, slots, grid), [1, 0])


def test_reassignment_while_followers_are_away_and_never_once_settled():
    field_ = ObstacleField(())
    cfg = SlotAssignmentConfig(reassign_s=0.5)
    sa = SlotAssignment(field_, ARENA, cfg, dt_s=0.25)
    wanted = np.array([[2.8, 2.3], [2.8, 1.2]])
    sa.latch(GOAL, wanted, np.array([[2.8, 2.2], [2.8, 1.3]]), field_.base_xy_m)
    np.testing.assert_allclose(sa.slots_xy_m, wanted)
    # the followers end up on the wrong sides (far from their slots): the next check swaps them
    swapped = np.array([[2.8, 1.3], [2.8, 2.2]])
    sa.update(swapped)
    np.testing.assert_allclose(sa.update(swapped), wanted[::-1])
    assert sa.reassignments == 1
    for _ in range(8):  # settled: no more changes
        np.testing.assert_allclose(sa.update(wanted[::-1]), wanted[::-1])
    assert sa.reassignments == 1


def test_rest_deflection_is_half_k_over_m_h_squared_times_the_penetration_capped():
    dist = np.array([[0.25]])
    normal = np.array([[[0.0, 1.0]]])
    u = rest_deflection_m(dist, normal, np.array([0.65]), np.array([1.0]), np.array([9.0]), 0.3)
    assert u == pytest.approx(np.array([[0.0, 0.5 * 9.0 * 0.3**2 * 0.4]]))
    big = rest_deflection_m(dist, normal, np.array([0.65]), np.array([1.0]), np.array([900.0]), 0.3)
    assert big[0, 1] == pytest.approx(0.4)  # never past the edge of the deflection region


def ring_scenario(followers: int) -> Scenario:
    """Poles on the formation circle around the goal (R = 0.5 m for 8 followers)."""
    angles = SwarmSettings(followers).angles_rad()
    spots = GOAL + formation_offsets_m(angles[[0, 3, 6]], 0.5)[:, :2]
    poles = tuple(Obstacle(f"pole_{k}", "cylinder", x, y, radius_m=0.08) for k, (x, y) in enumerate(spots))
    return Scenario("ring", ARENA, poles, (0.7, 1.75), tuple(GOAL), SwarmSettings(followers))


def paper_flight(name: str, followers: int, config: FlightConfig):
    """A paper scene flown with ``followers`` followers at campaign settings (its first campaign run)."""
    entries = load_campaign_entries(PAPER_SCENARIOS / "index.yaml")
    i, entry = next((i, e) for i, e in enumerate(entries) if e.scenario.name == name)
    sc = replace(entry.scenario, swarm=replace(entry.scenario.swarm, num_followers=followers))
    campaign = CampaignConfig()
    cfg = replace(
        config,
        start_jitter_m=campaign.start_jitter_m,
        simulator=replace(config.simulator, pose_noise_m=campaign.pose_noise_m),
    )
    path = plan_on_scenario(ScenarioAStarPlanner(), entry.scenario).path_m
    return fly(sc, path, default_parameter_table(), cfg, rng=np.random.default_rng([0, i, 0]))


def test_eight_followers_do_not_stall_behind_the_poles_at_the_goal(monkeypatch):
    # E6_B: four poles and a person around the goal; several slots lie behind poles or in their bands
    result = paper_flight("E6_B", 8, QUIET)
    m = result.metrics
    assert result.success, m["failed_drones"]
    assert m["drone_contacts"] == 0 and m["collisions"] == 0
    assert not [d for d in m["drones"] if d["reason"] == "stalled"]
    # each follower on its own impedance-moved slot instead: some stall behind a pole (with the leader that
    # tracks its reference with the drone's lag; the lag-free leader happens to bring all 8 in here)
    lagging = APFConfig(feedforward_lag=False, max_reference_lead_m=0.6)
    off = replace(
        QUIET,
        controller=replace(
            ControllerConfig(),
            apf=lagging,
            drone=DroneModel(max_accel_m_s2=3.0),
            slot_assignment=SlotAssignmentConfig(enabled=False),
            shaping=ShapingConfig(enabled=False),  # shaped setpoints happen to bring all 8 in here too
            # and the leader on its path: the space-time plan's way past the person happens to bring them in
            people=replace(ControllerConfig().people, space_time=False),
        ),
    )
    import impedance_diffusion.control.controller as controller_module

    monkeypatch.setattr(controller_module, "LEADER_FOLLOWER_GAP_M", 0.0)  # the leader presses on, as it used to
    baseline = paper_flight("E6_B", 8, off)
    assert not baseline.success
    assert [d for d in baseline.metrics["drones"] if d["reason"] == "stalled"]


def test_the_reported_slot_is_the_assigned_slot_the_follower_was_sent_to():
    sc = ring_scenario(8)
    cfg = replace(QUIET, settle_time_s=1.0)  # stop early: followers are still on their way
    result = fly(
        sc, np.array([sc.start_m, sc.goal_m]), default_parameter_table(), cfg, rng=np.random.default_rng(0)
    )
    log = result.log
    assert result.metrics["leader_time_to_goal_s"] is not None
    # the slots the success rule reads (circle + reported offset) stay fixed in the world after the latch
    unit = formation_offsets_m(log.angles_rad, 1.0)[:, :2]
    slots = log.pos_m[:, :1, :2] + log.separation_m[:, None, None] * unit + log.deflection_m  # (T, F, 2)
    after = log.t_s >= result.metrics["leader_time_to_goal_s"] + 0.2
    drift = np.abs(slots[after] - slots[after][-1]).max(axis=(1, 2))
    assert drift.max() < 0.02  # (measured leader jitter only)
    field_ = ObstacleField(sc.obstacles)
    assert field_.query(slots[after][-1])[0].min() >= Clearances().slot_m - 0.02
    errors = slot_errors_m(log.measured_pos_m[-1], log.angles_rad, log.separation_m[-1], log.deflection_m[-1])
    np.testing.assert_allclose(errors, [d["final_error_m"] for d in result.metrics["drones"][1:]], atol=1e-9)
