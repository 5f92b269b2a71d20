"""The followers' stages, each alone: links, formation targets, the obstacle push, the safety projection."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from impedance_diffusion.control.controller import ControllerConfig
from impedance_diffusion.control.followers.stages import (
    FollowerStep,
    FormationLinks,
    FormationTargets,
    ObstacleDeflection,
    SafetyProjection,
    TargetProjection,
)
from impedance_diffusion.control.formation import FormationConfig
from impedance_diffusion.control.hysteresis import HysteresisConfig, HysteresisSwitch
from impedance_diffusion.control.obstacle_impedance import ObstacleImpedance

from ..views import World, person, pole, state

ANGLES = np.array([2 * np.pi / 3, 4 * np.pi / 3])
CFG = ControllerConfig()


def _start(leader_xy=(1.0, 1.75)) -> FollowerStep:
    return FollowerStep(leader_setpoint_m=np.array([*leader_xy, 1.0]), yielding=np.zeros(2, bool))


def test_a_follower_near_a_person_takes_the_persons_link_the_other_keeps_the_hard_one():
    world = World((person(0.6, 2.6), pole(3.0, 3.0)))
    stage = FormationLinks(world.table, HysteresisSwitch(2, HysteresisConfig()))
    view = world.view(state([[1.0, 1.75], [0.6, 2.2], [0.6, 1.3]]))
    out = stage.apply(view, _start())
    np.testing.assert_array_equal(out.human_mode, [True, False])
    np.testing.assert_array_equal(out.links[0], world.table.drone_drone[0])
    np.testing.assert_array_equal(out.links[1], view.active.hard_link)


def test_targets_lie_on_the_formation_circle_around_the_leaders_setpoint():
    world = World((pole(3.0, 3.0),))
    view = world.view(state([[1.0, 1.75], [0.6, 2.0], [0.6, 1.5]]))
    step = replace(_start((1.2, 1.75)), formation_m=np.zeros((2, 3)), separation_m=0.5)
    out = FormationTargets(ANGLES, FormationConfig()).apply(view, step)
    np.testing.assert_allclose(np.hypot(*(out.targets_m[:, :2] - [1.2, 1.75]).T), [0.5, 0.5])
    np.testing.assert_allclose(out.slot_offset_m, 0.0)  # the paper's slots: nothing turned
    spacing = np.hypot(*(out.targets_m[0, :2] - out.targets_m[1, :2]))
    assert out.pair_separation_m[0, 1] == min(FormationConfig().min_separation_m, 0.8 * spacing)


def test_a_target_inside_a_poles_deflection_radius_is_pushed_away_from_it():
    world = World((pole(0.6, 2.3),))
    imp = ObstacleImpedance(
        2, world.table.deflection_m, *world.table.drone_obstacle.T, CFG.obstacle_impedance
    )
    view = world.view(state([[1.0, 1.75], [0.6, 2.0], [0.6, 1.5]]))
    targets = np.array([[0.6, 2.0, 1.0], [0.6, 1.5, 1.0]])
    step = replace(_start(), targets_m=targets, slot_offset_m=np.zeros((2, 2)))
    stage = ObstacleDeflection(imp, CFG.dt_s)
    out = stage.apply(view, step)
    for _ in range(5):  # the push builds up over the first steps (finite differences)
        out = stage.apply(view, step)
    assert out.xy_m[0, 1] < 2.0 and out.pair_deflection_m[0, 0] > 0  # pushed along -y, away from the pole
    np.testing.assert_allclose(out.xy_m[1], [0.6, 1.5])  # the other is outside the radius
    np.testing.assert_allclose(out.slot_offset_m, out.xy_m - targets[:, :2], atol=1e-12)


def test_the_projection_keeps_targets_clear_of_obstacles_and_walls_and_apart():
    world = World((pole(0.6, 2.3),))
    view = world.view(state([[1.0, 1.75], [0.6, 2.0], [0.6, 1.5]]))
    project = TargetProjection(CFG.formation, CFG.obstacle_impedance, CFG.clearances.obstacle_m, 1)
    wanted = np.array([[0.6, 2.2], [-0.2, 1.5]])  # inside the pole, outside the arena
    step = replace(_start(), xy_m=wanted, pair_separation_m=np.full((2, 2), 0.3))
    out = SafetyProjection(project).apply(view, step)
    np.testing.assert_array_equal(out.wanted_xy_m, wanted)
    clearance = CFG.clearances.obstacle_m
    assert world.field.query(out.xy_m[:1])[0][0, 0] >= clearance - 1e-9
    assert out.xy_m[1, 0] >= clearance - 1e-9


FLOWN = replace(CFG.obstacle_impedance, at_flown_slot=True, lead_return=True)


def _deflection(world: World, config) -> ObstacleDeflection:
    imp = ObstacleImpedance(2, world.table.deflection_m, *world.table.drone_obstacle.T, config)
    return ObstacleDeflection(imp, CFG.dt_s, CFG.drone.tracking_lag_s)


def test_the_push_is_evaluated_where_the_drone_flies_its_target_not_a_tracking_lag_ahead():
    # The targets lead their drones by the leader's velocity command times the tracking lag (0.4 m here). A target
    # 0.55 m from the pole's surface (inside its 0.65 m radius) whose drone flies it 0.4 m farther back is not
    # pushed yet; at the target itself (the paper's x_j) it is.
    world = World((pole(0.6, 2.3),))
    view = world.view(state([[1.0, 1.35], [0.6, 1.2], [0.6, 0.6]]))
    targets = np.array([[0.6, 1.6, 1.0], [0.6, 1.0, 1.0]])
    step = replace(
        _start(), targets_m=targets, slot_offset_m=np.zeros((2, 2)), lag_lead_m=np.array([0.0, 0.4])
    )
    at_target = _deflection(world, CFG.obstacle_impedance)  # the default: at the targets
    flown = _deflection(world, FLOWN)
    for _ in range(4):
        pushed, held = at_target.apply(view, step), flown.apply(view, step)
    assert pushed.xy_m[0, 1] < 1.6 - 0.02  # pushed along -y, away from the pole
    np.testing.assert_allclose(held.xy_m, targets[:, :2])  # its drone is still outside the radius
    nearer = replace(step, targets_m=targets + [0.0, 0.5, 0.0])  # now the drone flies it inside the radius
    for _ in range(4):
        out = flown.apply(view, nearer)
    assert out.xy_m[0, 1] < 2.1 - 0.02 and out.pair_deflection_m[0, 0] > 0


def test_a_shrinking_push_is_sent_a_tracking_lag_ahead_of_its_decay_a_growing_one_as_it_is():
    world = World((pole(0.6, 2.3),))
    view = world.view(state([[1.0, 1.75], [0.6, 2.0], [0.6, 1.0]]))
    plain = _deflection(world, replace(FLOWN, lead_return=False))
    led = _deflection(world, FLOWN)
    # the target enters the radius, stops, and leaves it again along -y at 0.5 m/s
    ys = [1.9, 1.88, 1.86, 1.84, 1.82, 1.8, 1.8, 1.8] + [1.8 - 0.5 * CFG.dt_s * k for k in range(1, 9)]
    last, shrank = 0.0, 0
    for y in ys:
        step = replace(
            _start(),
            targets_m=np.array([[0.6, y, 1.0], [0.6, 1.0, 1.0]]),
            slot_offset_m=np.zeros((2, 2)),
            lag_lead_m=np.zeros(2),
        )
        push_a = plain.apply(view, step).xy_m[0] - [0.6, y]
        push_b = led.apply(view, step).xy_m[0] - [0.6, y]
        size = np.linalg.norm(push_a)
        if size >= last:  # growing or steady: sent as it is
            np.testing.assert_allclose(push_b, push_a, atol=1e-12)
        else:  # shrinking: less than the plain push, the same way (never past the slot)
            assert np.linalg.norm(push_b) <= size and push_b @ push_a >= 0.0
            shrank += np.linalg.norm(push_b) < size - 1e-6
        last = size
    assert shrank >= 4
