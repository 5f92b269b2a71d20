"""Every setpoint a flight sends is one a drone can fly: random flights in the simulator and the demo's dry run."""

from __future__ import annotations

import numpy as np
import pytest

from impedance_diffusion.assets import data_file
from impedance_diffusion.backends.crazyflie.setpoint_log import read_setpoints_csv
from impedance_diffusion.cli.main import main
from impedance_diffusion.control.controller import ControllerConfig
from impedance_diffusion.control.shaping import ShapingConfig
from impedance_diffusion.flight.loop import FlightConfig, fly
from impedance_diffusion.flight.metrics import max_setpoint_step_m
from impedance_diffusion.planning.scenario_planning import ScenarioAStarPlanner, plan_on_scenario
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.world.scenario import Arena, Obstacle, Scenario, SwarmSettings
from tests.golden_script import golden_control as golden

CONTROL = ControllerConfig(shaping=ShapingConfig(enabled=True))
BOUND_M = CONTROL.shaping.max_step_m(CONTROL.dt_s)  # v_max dt + a_max dt^2 / 2
TOL_M = 1e-6  # float rounding
#: setpoints.csv keeps 6 decimals: each coordinate of a step read back is off by up to 1e-6 m, its length by up
#: to sqrt(3) e-6 m (a step at the bound read back 1.06e-6 m over it)
CSV_TOL_M = np.sqrt(3.0) * 1e-6 + TOL_M


def random_scene(seed: int) -> Scenario:
    """Poles and a standing person scattered between a start on the left and a goal on the right."""
    rng = np.random.default_rng(seed)
    start, goal = (0.6, rng.uniform(1.0, 2.5)), (2.9, rng.uniform(1.0, 2.5))
    obstacles: list[Obstacle] = []
    while len(obstacles) < int(rng.integers(2, 5)):
        x, y = rng.uniform(1.2, 2.3), rng.uniform(0.6, 2.9)
        kind = "human" if not obstacles and rng.random() < 0.5 else "cylinder"
        radius = 0.25 if kind == "human" else float(rng.uniform(0.08, 0.2))
        if all(np.hypot(x - o.x_m, y - o.y_m) > 0.8 for o in obstacles):
            obstacles.append(Obstacle(f"{kind}_{len(obstacles)}", kind, x, y, radius_m=radius, height_m=2.0))
    followers = int(rng.integers(1, 4))
    return Scenario(
        f"random_{seed}", Arena(3.5, 3.5, 1.0), tuple(obstacles), start, goal, SwarmSettings(followers)
    )


@pytest.mark.parametrize("seed", range(4))
def test_no_setpoint_step_exceeds_what_a_drone_can_fly(seed):
    scenario = random_scene(seed)
    plan = plan_on_scenario(ScenarioAStarPlanner(), scenario)
    config = FlightConfig(write_plots=False, write_animation=False, max_time_s=25.0, controller=CONTROL)
    result = fly(scenario, plan.path_m, default_parameter_table(), config, rng=np.random.default_rng(seed))
    steps = max_setpoint_step_m(result.log.setpoints_m)
    assert steps.max() <= BOUND_M + TOL_M, f"largest step per drone {np.round(steps, 3)} > {BOUND_M:.4f} m"
    assert result.metrics["collisions"] == 0


def test_shaped_followers_hold_their_slots_and_the_leader_cruises_steadily_in_open_flight():
    """Shaped, the followers' setpoints move with the leader's (lag-led) setpoint, so the drones keep the
    formation while the leader speeds up and slows down; the leader's shaped speed does not oscillate."""
    scenario = Scenario("open", Arena(3.5, 3.5, 1.0), (), (0.7, 1.75), (2.8, 1.75), SwarmSettings(2))
    config = FlightConfig(write_plots=False, write_animation=False, max_time_s=25.0, controller=CONTROL)
    path = np.array([scenario.start_m, scenario.goal_m])
    result = fly(scenario, path, default_parameter_table(), config, rng=np.random.default_rng(0))
    assert result.success
    assert result.metrics["formation_error_rms_m"] < 0.03
    x = result.log.pos_m[:, 0, 0]
    setpoint_speed = np.linalg.norm(np.diff(result.log.setpoints_m[:, 0, :2], axis=0), axis=1) / CONTROL.dt_s
    cruise = setpoint_speed[(x[1:] > 1.2) & (x[1:] < 2.2)]
    assert cruise.size > 10 and cruise.max() - cruise.min() < 0.1, np.round(cruise, 2)


@pytest.mark.parametrize(
    ("scene", "speed_m_s", "run"),
    [("E7_B", 1.0, 0), ("E8_A", 0.7, 2), ("E7_A", 1.4, 0)],
)
def test_shaped_followers_keep_clear_of_the_walkers_they_yield_to_and_of_each_other(scene, speed_m_s, run):
    """Walker-sweep runs where shaped followers met a person or each other: a yielding follower's setpoint
    trailed the yield's (E8_A), the leader's separation pushed a yielding follower into the walker (E7_B),
    two followers' lagging setpoints crossed (E7_A at 1.4 m/s). Shaped, they arrive without a contact."""
    keys, scenario, path, rng, _ = next(
        flight
        for flight in golden.runs_of("walkers", {scene})
        if flight[0]["speed_m_s"] == speed_m_s and flight[0]["run"] == run
    )
    result = fly(scenario, path, default_parameter_table(), golden.campaign_flight_config(True), rng=rng)
    assert result.success and result.metrics["collisions"] == 0, result.metrics["collision_events"]
    assert max_setpoint_step_m(result.log.setpoints_m).max() <= BOUND_M + TOL_M


def _largest_steps_m(setpoints_csv) -> dict[int, float]:
    """drone -> largest step between two consecutive setpoints of a dry run's setpoints.csv, metres."""
    rows = read_setpoints_csv(setpoints_csv)  # t_s, drone, x, y, z, yaw (world frame)
    drones = np.unique(rows[:, 1]).astype(int)
    assert drones.size >= 2 and rows.shape[0] > 50 * drones.size
    steps = {}
    for drone in drones:
        xyz = rows[rows[:, 1] == drone, 2:5]
        steps[int(drone)] = float(np.linalg.norm(np.diff(xyz, axis=0), axis=1).max())
    return steps


def test_the_crazyflie_dry_run_streams_feasible_setpoints_unless_told_not_to_shape(tmp_path):
    """`impdiff fly ... --backend crazyflie --dry-run`: shaped by default, every drone's setpoints.csv step
    within the bound; with `--no-shape-setpoints` a follower's setpoint jumps past it."""
    from ..conftest import PAPER_SCENARIOS

    common = [str(PAPER_SCENARIOS / "e6_a.yaml"), "--planner", "astar", "--no-animation"]
    common += ["--backend", "crazyflie", "--dry-run", "--swarm", str(data_file("swarm_example.yaml"))]
    assert main(["fly", *common, "--out", str(tmp_path / "shaped")]) == 0
    shaped = _largest_steps_m(tmp_path / "shaped" / "setpoints.csv")
    assert max(shaped.values()) <= BOUND_M + CSV_TOL_M, shaped
    assert main(["fly", *common, "--out", str(tmp_path / "unshaped"), "--no-shape-setpoints"]) == 0
    assert max(_largest_steps_m(tmp_path / "unshaped" / "setpoints.csv").values()) > 2 * BOUND_M


@pytest.mark.slow
def test_the_demo_dry_run_streams_feasible_setpoints(tmp_path, monkeypatch):
    """`impdiff run` with the Makefile's demo flags on the Crazyflie backend, dry run: setpoints.csv's steps."""
    monkeypatch.setenv("IMPDIFF_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "demo"
    args = ["run", "--image", str(data_file("e6_ceiling_1920x1080.png")), "--camera", "pinhole:4.4,78"]
    args += ["--arena", "3.5,3.5", "--start", "0.8,1.75", "--goal", "2.7,1.75", "--out", str(out)]
    args += ["--backend", "crazyflie", "--dry-run", "--swarm", str(data_file("swarm_example.yaml"))]
    assert main(args) == 0
    rows = read_setpoints_csv(out / "setpoints.csv")  # t_s, drone, x, y, z, yaw (world frame)
    drones = np.unique(rows[:, 1]).astype(int)
    assert drones.size >= 2 and rows.shape[0] > 50 * drones.size
    for drone in drones:
        xyz = rows[rows[:, 1] == drone, 2:5]
        step = np.linalg.norm(np.diff(xyz, axis=0), axis=1).max()
        assert step <= BOUND_M + CSV_TOL_M, f"drone {drone}: a {step:.3f} m step > {BOUND_M:.4f} m"
