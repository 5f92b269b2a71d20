"""The obstacle table: every parameter the controller reads, per obstacle, from the parameter source."""

from __future__ import annotations

import numpy as np
import pytest

from impedance_diffusion.control.obstacles import ObstacleTable
from impedance_diffusion.world.obstacle_field import ObstacleField

from .views import TABLE, person, pole


def test_the_table_holds_each_obstacles_class_parameters_in_field_order():
    field = ObstacleField((pole(1.0, 1.0), person(2.0, 2.0)))
    table = ObstacleTable.build(TABLE, field, "cylinder", "cylinder")
    human, cylinder = TABLE.for_class("human"), TABLE.for_class("cylinder")
    np.testing.assert_array_equal(table.soft, [False, True])
    np.testing.assert_allclose(
        table.deflection_m, [cylinder.obstacle_deflection_m, human.obstacle_deflection_m]
    )
    np.testing.assert_allclose(
        table.separation_m, [cylinder.separation_distance_m, human.separation_distance_m]
    )
    np.testing.assert_allclose(
        table.drone_obstacle[1],
        [
            human.drone_obstacle.mass_kg,
            human.drone_obstacle.stiffness_n_per_m,
            human.drone_obstacle.damping_ns_per_m,
        ],
    )
    np.testing.assert_allclose(table.radius_m, [0.15, 0.25])
    assert table.speed_limit_m_s[1] == human.max_speed_near_m_s
    assert table.speed_limit_radius_m[1] == human.speed_limit_radius_m
    if cylinder.max_speed_near_m_s is None:  # a class without a limit: inf within radius 0
        assert table.speed_limit_m_s[0] == np.inf and table.speed_limit_radius_m[0] == 0.0
    assert table.has_speed_limits and table.num_obstacles == 2


def test_an_empty_scene_has_an_empty_table_and_the_default_class():
    table = ObstacleTable.build(TABLE, ObstacleField(()), "cylinder", "cylinder")
    assert table.num_obstacles == 0 and not table.has_speed_limits
    assert table.default == TABLE.for_class("cylinder")



def test_the_person_keep_distance_is_table_i_s_person_clearance_plus_the_drone_radius():
    from impedance_diffusion.control.drone import DroneModel
    from impedance_diffusion.control.people.yielding import PeopleConfig

    table = ObstacleTable.build(TABLE, ObstacleField((person(1.0, 1.0), pole(2.0, 1.0))), "cylinder", "cylinder")
    assert table.min_clearance_m.tolist() == [0.30, 0.0]
    keep = table.person_keep_m(DroneModel().radius_m)
    assert keep == pytest.approx(0.35)
    assert PeopleConfig().min_separation_m == pytest.approx(keep)  # the people layer's default is this figure
    no_people = ObstacleTable.build(TABLE, ObstacleField((pole(2.0, 1.0),)), "cylinder", "cylinder")
    assert no_people.person_keep_m(0.05) == 0.0
