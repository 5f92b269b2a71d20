"""The shaping stage: every drone's setpoint within its speed and acceleration limits, clear of obstacles."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from impedance_diffusion.control.shaping import SetpointShaper, ShapingConfig
from impedance_diffusion.errors import ConfigError

from .views import World, person, pole, state

DT_S = 1.0 / 24.0
CONFIG = ShapingConfig(enabled=True)
BOUND_M = CONFIG.max_step_m(DT_S)
TOL = 1e-9

targets = st.lists(
    st.tuples(st.floats(0.2, 3.3), st.floats(0.2, 3.3)), min_size=2, max_size=60
)  # anywhere in the arena, each step a jump of up to 4 m


def _fly(
    world: World,
    sequence,
    start=(0.5, 0.5),
    follow_target_velocity=False,
    lead_s=0.0,
    obstacle_clearance_m=None,
    walking_m_s=None,
):
    """The shaped setpoints of one drone for ``sequence`` of targets; ``walking_m_s``: (O, 2) the obstacles are
    walkers at these velocities (where they stand in ``world``)."""
    shaper = SetpointShaper(1, CONFIG, DT_S, obstacle_clearance_m)
    swarm = state([list(start)])
    shaper.reset(swarm.pos_m)
    view = world.view(swarm)
    if walking_m_s is not None:
        velocity = np.asarray(walking_m_s, float)
        view = replace(view, walking=np.ones(len(velocity), bool), obstacle_velocity_m_s=velocity)
    out, vel, acc = [np.array(start)], [], []
    for target in sequence:
        out.append(shaper.shape(slice(0, 1), np.array([target]), view, follow_target_velocity, lead_s=lead_s)[0])
        vel.append(shaper.velocity_m_s[0].copy())
        acc.append(shaper.accel_m_s2[0].copy())
    return np.array(out), np.array(vel), np.array(acc)


@settings(max_examples=60, deadline=None)
@given(sequence=targets, lead=st.booleans(), lead_s=st.sampled_from([0.0, 0.2, 0.45]))
def test_no_step_exceeds_what_the_drone_can_fly(sequence, lead, lead_s):
    world = World((pole(1.75, 1.75),), num_drones=1, people=False)
    points, vel, acc = _fly(world, sequence, follow_target_velocity=lead, lead_s=lead_s)
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    assert steps.max() <= BOUND_M + TOL
    assert np.linalg.norm(vel, axis=1).max() <= CONFIG.max_speed_m_s + TOL
    assert np.linalg.norm(acc, axis=1).max() <= CONFIG.max_accel_m_s2 + TOL


def test_a_jump_is_flown_to_without_overshoot_and_reached():
    world = World((), num_drones=1, people=False)
    points, vel, _ = _fly(world, [(1.5, 0.5)] * 48)
    assert points[:, 0].max() <= 1.5 + 1e-3  # not past the target (by under a millimetre)
    assert np.allclose(points[-1], (1.5, 0.5), atol=1e-6) and np.linalg.norm(vel[-1]) < 1e-6
    assert np.linalg.norm(np.diff(points, axis=0), axis=1).max() == pytest.approx(BOUND_M, rel=0.05)


def test_the_leader_tracks_a_smooth_target_without_lag():
    world = World((), num_drones=1, people=False)
    ramp = [(0.5 + 0.04 * k, 0.5) for k in range(1, 40)]  # 0.96 m/s
    points, _, _ = _fly(world, ramp, follow_target_velocity=True)
    assert abs(points[-1, 0] - ramp[-1][0]) < 0.01
    behind, _, _ = _fly(world, ramp)  # without: the braking distance behind, u^2 / (2 a)
    assert ramp[-1][0] - behind[-1, 0] == pytest.approx(0.96**2 / (2 * CONFIG.max_accel_m_s2), abs=0.04)


def test_a_target_jumping_across_a_pole_is_not_followed_through_it():
    world = World((pole(1.75, 1.75),), num_drones=1, people=False)
    sequence = [(1.75, 1.35)] * 10 + [(1.75, 2.15)] * 60  # both 0.25 m from the surface, either side
    points, _, _ = _fly(world, sequence, start=(1.75, 1.35))
    dist, _ = world.field.query(points)
    assert dist.min() >= min(CONFIG.clearance_m, 0.25) - BOUND_M  # at most one step into the band
    assert np.linalg.norm(np.diff(points, axis=0), axis=1).max() <= BOUND_M + TOL


def test_a_target_jumping_round_a_person_keeps_the_persons_own_clearance():
    """A person's protective separation (0.35 m centre to surface, the controller's ``person_keep``) is kept by
    the setpoints as by the targets: with only the obstacles' 0.15 m, the lagging setpoint cut the corner."""
    world = World((person(1.75, 1.75),), num_drones=1, people=False)
    sequence = [(1.75, 1.1)] * 10 + [(2.4, 1.75)] * 60  # both 0.40 m from the surface, a quarter turn apart
    kept, _, _ = _fly(world, sequence, start=(1.75, 1.1), obstacle_clearance_m=np.array([0.35]))
    cut, _, _ = _fly(world, sequence, start=(1.75, 1.1))
    dist_kept, dist_cut = world.field.query(kept)[0].min(), world.field.query(cut)[0].min()
    assert dist_kept >= 0.35 - BOUND_M  # at most one step into the band
    assert dist_cut < 0.30
    assert np.linalg.norm(np.diff(kept, axis=0), axis=1).max() <= BOUND_M + TOL
    assert np.allclose(kept[-1], (2.4, 1.75), atol=1e-3)


def test_a_walker_closing_on_the_setpoint_is_kept_at_its_clearance_and_one_walking_away_is_not():
    """A walker's own clearance counts where it walks towards the setpoint (its yields keep it otherwise)."""
    world = World((person(1.75, 1.75),), num_drones=1, people=False)
    sequence = [(1.75, 1.1)] * 10 + [(2.4, 1.75)] * 60  # the corner between them lies south-east of the walker
    args = {"start": (1.75, 1.1), "obstacle_clearance_m": np.array([0.35])}
    closing, _, _ = _fly(world, sequence, walking_m_s=[[0.5, -0.5]], **args)
    away, _, _ = _fly(world, sequence, walking_m_s=[[-0.5, 0.5]], **args)
    assert world.field.query(closing)[0].min() >= 0.35 - BOUND_M
    assert world.field.query(away)[0].min() < 0.30


def test_disabled_sends_the_targets_as_they_are():
    world = World((), num_drones=1, people=False)
    shaper = SetpointShaper(1, ShapingConfig(enabled=False), DT_S)
    shaper.reset(state([[0.5, 0.5]]).pos_m)
    out = shaper.shape(slice(0, 1), np.array([[3.0, 3.0]]), world.view(state([[0.5, 0.5]])))
    assert np.array_equal(out, [[3.0, 3.0]])


@pytest.mark.parametrize("field", ["max_speed_m_s", "max_accel_m_s2", "clearance_m"])
def test_bad_limits_name_the_field(field):
    with pytest.raises(ConfigError, match=field):
        ShapingConfig(**{field: -1.0})


def _fly_formation(carried: bool, steps: int = 48):
    """A leader on a 0.96 m/s ramp and one follower whose target is 0.4 m to its side, shaped together."""
    world = World((), num_drones=2, people=False)
    shaper = SetpointShaper(2, CONFIG, DT_S)
    swarm = state([[0.5, 1.0], [0.5, 1.4]])
    shaper.reset(swarm.pos_m)
    view = world.view(swarm)
    follower = []
    for k in range(1, steps + 1):
        leader = np.array([[0.5 + 0.04 * k, 1.0]])
        shaper.shape(slice(0, 1), leader, view, follow_target_velocity=True)
        carrier = shaper.velocity_m_s[0] if carried else None
        follower.append(shaper.shape(slice(1, 2), leader + [0.0, 0.4], view, carrier_velocity_m_s=carrier)[0])
    return np.array(follower), leader[0] + [0.0, 0.4]


def test_a_follower_carried_at_the_leaders_velocity_holds_its_slot():
    points, slot = _fly_formation(carried=True)
    assert np.linalg.norm(points[-1] - slot) < 0.01  # on its slot, not the braking distance behind it
    assert np.linalg.norm(np.diff(points, axis=0), axis=1).max() <= BOUND_M + TOL
    behind, slot = _fly_formation(carried=False)
    assert slot[0] - behind[-1, 0] > 0.08  # uncarried: about u^2 / (2 a) + the step's own travel behind


def _keep_apart(positions, targets, steps=48):
    """Setpoints of drones at ``positions`` (leader first) shaped towards ``targets`` (the leader held on its
    own) and kept apart, one row per step."""
    n = len(positions)
    world = World((), num_drones=n, people=False)
    shaper = SetpointShaper(n, CONFIG, DT_S)
    swarm = state([list(p) for p in positions])
    shaper.reset(swarm.pos_m)
    view = world.view(swarm)
    targets = np.array(targets, float)
    rows = [swarm.pos_m[:, :2].copy()]
    for _ in range(steps):
        shaper.shape(slice(0, 1), np.array([positions[0]]), view, follow_target_velocity=True)
        shaper.shape(slice(1, n), targets, view)
        shaper.keep_apart(slice(1, n), 0.3, view, targets)
        rows.append(shaper.position_m.copy())
    return np.array(rows)


def test_a_follower_setpoint_is_kept_beyond_the_leaders_as_far_as_its_target_within_the_step_bound():
    """A follower whose target lies 0.3 m beyond the leader while its shaped setpoint would cut across the
    leader on the way: held 0.3 m beyond the leader's setpoint, each step within the bound."""
    points = _keep_apart([(1.0, 1.0), (1.0, 1.5)], [(1.3, 1.0)])[:, 1]
    assert (points[:, 1] - 1.0).min() >= 0.0  # never on the leader's far side
    assert np.linalg.norm(points - (1.0, 1.0), axis=1).min() >= CONFIG.min_drone_gap_m - 1e-9
    assert np.linalg.norm(np.diff(points, axis=0), axis=1).max() <= BOUND_M + TOL


def test_a_follower_setpoint_keeps_only_what_its_target_keeps_but_never_touches_the_leader():
    """A target on the leader (the obstacle clearance overrode its separation): the setpoint is not pushed
    0.3 m beyond the leader's along the line between them (towards whatever the target kept clear of), it
    goes to its target and stops ``min_drone_gap_m`` from the leader's setpoint."""
    points = _keep_apart([(1.0, 1.0), (1.0, 1.5)], [(1.0, 1.0)])[:, 1]
    assert np.linalg.norm(points - (1.0, 1.0), axis=1).min() >= CONFIG.min_drone_gap_m - 1e-9
    assert points[-1] == pytest.approx((1.0, 1.0 + CONFIG.min_drone_gap_m), abs=1e-6)
    assert np.linalg.norm(np.diff(points, axis=0), axis=1).max() <= BOUND_M + TOL


def test_two_followers_whose_targets_swap_sides_keep_their_order_and_never_meet():
    """Two followers side by side whose targets lie on the other's side: their shaped setpoints would pass
    through each other; kept apart, they stay in their order along the line joining them."""
    rows = _keep_apart([(0.5, 1.0), (1.5, 0.6), (1.5, 1.4)], [(1.5, 1.6), (1.5, 0.4)])
    f1, f2 = rows[:, 1], rows[:, 2]
    assert (f2[:, 1] - f1[:, 1]).min() >= CONFIG.min_drone_gap_m - 1e-9
    assert np.linalg.norm(np.diff(rows, axis=0), axis=2).max() <= BOUND_M + TOL


def test_a_yields_setpoint_is_reached_at_the_step_bound():
    """``step_towards`` (the leader's yield): straight at the target by the bound each step, then on it."""
    world = World((), num_drones=1, people=False)
    shaper = SetpointShaper(1, CONFIG, DT_S)
    swarm = state([[1.0, 1.0]])
    shaper.reset(swarm.pos_m)
    view = world.view(swarm)
    target = np.array([[1.5, 1.0]])
    points = [np.array([1.0, 1.0])] + [shaper.step_towards(slice(0, 1), target, view)[0] for _ in range(8)]
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    assert steps[:5] == pytest.approx([BOUND_M] * 5) and steps.max() <= BOUND_M + TOL
    assert np.allclose(points[-1], (1.5, 1.0)) and np.allclose(np.array(points)[:, 1], 1.0)
    assert np.linalg.norm(shaper.velocity_m_s[0]) <= CONFIG.max_speed_m_s + TOL


def test_out_of_a_yield_the_shaped_point_starts_at_the_drones_own_velocity():
    """A yield pulls the setpoint back by the step bound a step (2 m/s of setpoint motion); the shaped step
    after it starts from the drone's measured velocity, so the shaped point (the leader's reference: the
    setpoint less ``lead v``) stays by the setpoint and is not thrown ``lead`` x 2 m/s ahead of it."""
    world = World((), num_drones=1, people=False)
    shaper = SetpointShaper(1, CONFIG, DT_S)
    swarm = state([[1.0, 1.0]], vel_xy=[[0.4, 0.0]])
    shaper.reset(swarm.pos_m)
    view = world.view(swarm)
    for _ in range(3):  # towards a target 0.2 m ahead, led by 0.45 s of the shaped velocity
        shaper.shape(slice(0, 1), np.array([[1.2, 1.0]]), view, lead_s=0.45)
    shaper.step_towards(slice(0, 1), np.array([[0.8, 1.0]]), view)  # the yield: straight back
    assert np.linalg.norm(shaper.velocity_m_s[0]) == pytest.approx(CONFIG.max_speed_m_s)
    setpoint = shaper.shape(slice(0, 1), np.array([[1.2, 1.0]]), view, lead_s=0.45)[0]
    assert np.linalg.norm(shaper.velocity_m_s[0] - (0.4, 0.0)) <= CONFIG.max_accel_m_s2 * DT_S + TOL
    assert np.linalg.norm(shaper.point_m[0] - setpoint) <= 0.45 * (0.4 + CONFIG.max_accel_m_s2 * DT_S) + TOL
