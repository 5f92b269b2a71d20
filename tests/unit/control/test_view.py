"""The per-step view: one batched obstacle query, the followers' constraints, the active obstacle, walkers."""

from __future__ import annotations

import numpy as np

from .views import World, person, pole, state


def test_one_query_answers_for_the_apf_point_the_goal_the_followers_and_the_leader():
    world = World((pole(1.5, 1.75), person(2.5, 1.0)))
    swarm = state([[1.0, 1.75], [0.7, 2.0], [0.7, 1.5]])
    view = world.view(swarm, apf_point_m=(1.1, 1.75))
    points = np.array([[1.1, 1.75], [3.0, 1.75], [0.7, 2.0], [0.7, 1.5], [1.0, 1.75]])
    dist, normal = world.field.query(points)
    np.testing.assert_array_equal(view.dist_m, dist)
    np.testing.assert_array_equal(view.normal, normal)
    np.testing.assert_array_equal(view.leader_dist_m, dist[-1])
    np.testing.assert_array_equal(view.followers_dist_m, dist[2:4])
    assert view.active.index == 0 and view.active.kind == "cylinder"


def test_followers_keep_clear_of_walls_and_of_where_moving_obstacles_will_be():
    world = World((pole(1.5, 1.75), person(2.5, 1.0)))
    swarm = state([[1.0, 1.75], [0.7, 2.0], [0.7, 1.5]])
    still = world.view(swarm)
    assert still.follower_dist_m.shape == (2, 2 + 4)  # obstacles now, four walls
    np.testing.assert_allclose(still.follower_dist_m[0, 2:], [0.7, 2.8, 2.0, 1.5])
    moved = state([[1.0, 1.75], [0.7, 2.0], [0.7, 1.5]], t_s=0.1)
    view = world.view(moved, centres_m=[[1.5, 1.75], [2.5, 1.1]])  # the person walks at 1 m/s along +y
    assert view.follower_dist_m.shape == (2, 2 + 2 + 4)  # and both obstacles 0.45 s ahead
    ahead = world.field.query(np.array([[0.7, 2.0]]), np.array([[1.5, 1.75], [2.5, 1.55]]))[0][0]
    np.testing.assert_allclose(view.follower_dist_m[0, 2:4], ahead)


def test_walkers_come_from_the_people_model_and_the_lag_check_reads_last_steps():
    world = World((pole(1.5, 1.75), person(2.5, 1.0)))
    first = world.view(state([[1.0, 1.75], [0.7, 2.0], [0.7, 1.5]]))
    assert first.walkers is None and not first.walking.any()
    second = world.view(
        state([[1.0, 1.75], [0.7, 2.0], [0.7, 1.5]], t_s=0.1), centres_m=[[1.5, 1.75], [2.5, 1.1]]
    )
    np.testing.assert_array_equal(second.walking, [False, True])
    np.testing.assert_array_equal(second.walking_before, [False, False])
    np.testing.assert_allclose(second.walkers.velocity_m_s, [[0.0, 1.0]])
    np.testing.assert_allclose(second.leader_velocity_m_s, 0.0)


def test_a_soft_active_obstacle_leaves_the_hard_class_link_to_the_followers():
    world = World((person(1.3, 1.75), pole(3.0, 3.0)))
    view = world.view(state([[1.0, 1.75], [0.7, 2.0], [0.7, 1.5]]))
    assert view.active.kind == "human"
    np.testing.assert_array_equal(view.active.hard_link, world.table.hard_link)
    assert not np.array_equal(world.table.hard_link, world.table.drone_drone[0])
