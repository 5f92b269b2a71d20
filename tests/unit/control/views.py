"""Small worlds for the stage tests: a view built by the controller's own ViewBuilder."""

from __future__ import annotations

import numpy as np

from impedance_diffusion.control.obstacles import ObstacleTable
from impedance_diffusion.control.people.model import PeopleModel
from impedance_diffusion.control.people.stages import SpeedLimits
from impedance_diffusion.control.people.tracks import ObstacleTracks
from impedance_diffusion.control.people.yielding import PeopleConfig
from impedance_diffusion.control.view import StepView, ViewBuilder
from impedance_diffusion.retrieval.database import default_parameter_table
from impedance_diffusion.swarm_state import SwarmState
from impedance_diffusion.world.obstacle_field import ObstacleField
from impedance_diffusion.world.scenario import Arena, Obstacle

TABLE = default_parameter_table()
ARENA = Arena(3.5, 3.5, 1.0)


def pole(x: float, y: float, name: str = "pole") -> Obstacle:
    return Obstacle(name, "cylinder", x, y, radius_m=0.15, height_m=2.0)


def person(x: float, y: float, name: str = "person") -> Obstacle:
    return Obstacle(name, "human", x, y, radius_m=0.25)


def state(pos_xy: list[list[float]], vel_xy: list[list[float]] | None = None, t_s: float = 0.0) -> SwarmState:
    pos = np.array([[x, y, 1.0] for x, y in pos_xy])
    vel = np.zeros_like(pos) if vel_xy is None else np.array([[vx, vy, 0.0] for vx, vy in vel_xy])
    return SwarmState(pos, vel, t_s)


class World:
    """An obstacle field, its table, a people model and a view builder (campaign defaults)."""

    def __init__(self, obstacles: tuple[Obstacle, ...], num_drones: int = 3, people: bool = True) -> None:
        self.field = ObstacleField(obstacles)
        self.table = ObstacleTable.build(TABLE, self.field, "cylinder", "cylinder")
        self.tracks = ObstacleTracks(self.field.num_obstacles)
        self.people = PeopleModel(self.tracks, num_drones, PeopleConfig()) if people else None
        limits = SpeedLimits(self.table, PeopleConfig(), 1.5)
        self.builder = ViewBuilder(
            self.field, self.table, ARENA, self.tracks, people, "cylinder", 0.45, 0.1, limits.caps_m_s
        )

    def view(
        self,
        swarm: SwarmState,
        centres_m: np.ndarray | None = None,
        apf_point_m=None,
        goal_m=(3.0, 1.75),
    ) -> StepView:
        centres = self.field.base_xy_m if centres_m is None else np.asarray(centres_m, float)
        apf = swarm.pos_m[0, :2] if apf_point_m is None else np.asarray(apf_point_m, float)
        return self.builder.build(swarm, centres, apf, np.asarray(goal_m, float))
