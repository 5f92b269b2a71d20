"""The obstacle table: every obstacle's impedance parameters as one typed struct of arrays.

Built once per flight from a :class:`~impedance_diffusion.control.parameter_source.ParameterSource` (one
``for_obstacle`` call per obstacle, in the field's order); the controller's stages read these arrays and
nothing else of the parameters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from impedance_diffusion.control.parameter_source import LinkLike, ParametersLike, ParameterSource
from impedance_diffusion.world.obstacle_field import ObstacleField


def link_array(links: list[LinkLike]) -> np.ndarray:
    """(K, 3) ``[mass_kg, stiffness_n_per_m, damping_ns_per_m]`` of each link."""
    rows = [[lk.mass_kg, lk.stiffness_n_per_m, lk.damping_ns_per_m] for lk in links]
    return np.array(rows, float).reshape(-1, 3)


@dataclass(frozen=True)
class ObstacleTable:
    """Per-obstacle parameters, (O,) arrays in the obstacle field's order.

    Attributes:
        kinds: (O,) scenario class of each obstacle.
        soft: (O,) bool, the obstacle is a person (its parameters are soft): the one definition of a person that
            the controller's stages, the flight loop and re-planning share.
        drone_drone: (O, 3) the class's drone--drone link ``[m, k, d]``.
        drone_obstacle: (O, 3) the class's drone--obstacle link ``[m, k, d]``.
        separation_m: (O,) formation radius while the obstacle is the active one.
        deflection_m: (O,) deflection radius ``d_def``.
        tolerance_m: (O,) waypoint tolerance while the obstacle is the active one.
        speed_limit_m_s: (O,) speed limit near the obstacle (inf: none).
        speed_limit_radius_m: (O,) surface distance within which that limit holds (0: none).
        min_clearance_m: (O,) the class's smallest surface-to-surface distance from a drone (0: none of its own).
        radius_m: (O,) bounding radius of each footprint.
        default: parameters of the default class (no obstacle in the scene).
        default_link: (3,) the default class's drone--drone link.
        hard_link: (3,) the hard class's drone--drone link (used while the active obstacle is soft).
    """

    kinds: tuple[str, ...]
    soft: np.ndarray
    drone_drone: np.ndarray
    drone_obstacle: np.ndarray
    separation_m: np.ndarray
    deflection_m: np.ndarray
    tolerance_m: np.ndarray
    speed_limit_m_s: np.ndarray
    speed_limit_radius_m: np.ndarray
    min_clearance_m: np.ndarray
    radius_m: np.ndarray
    default: ParametersLike
    default_link: np.ndarray
    hard_link: np.ndarray

    @classmethod
    def build(
        cls, parameters: ParameterSource, field_: ObstacleField, default_class: str, hard_class: str
    ) -> ObstacleTable:
        """The table of ``field_``'s obstacles (``parameters.for_obstacle`` once each)."""
        per = [parameters.for_obstacle(o.name, o.kind) for o in field_.obstacles]
        default = parameters.for_class(default_class)
        limit = [p.max_speed_near_m_s for p in per]
        return cls(
            kinds=tuple(field_.kinds),
            soft=np.array([bool(p.soft) for p in per], dtype=bool),
            drone_drone=link_array([p.drone_drone for p in per]),
            drone_obstacle=link_array([p.drone_obstacle for p in per]),
            separation_m=np.array([p.separation_distance_m for p in per], float),
            deflection_m=np.array([p.obstacle_deflection_m for p in per], float),
            tolerance_m=np.array([p.global_path_tolerance_m for p in per], float),
            speed_limit_m_s=np.array([np.inf if v is None else float(v) for v in limit], float),
            speed_limit_radius_m=np.array([p.speed_limit_radius_m or 0.0 for p in per], float),
            min_clearance_m=np.array([p.min_clearance_m or 0.0 for p in per], float),
            radius_m=np.array([o.bounding_radius_m() for o in field_.obstacles], float),
            default=default,
            default_link=link_array([default.drone_drone])[0],
            hard_link=link_array([parameters.for_class(hard_class).drone_drone])[0],
        )

    @property
    def num_obstacles(self) -> int:
        return self.soft.size

    def person_keep_m(self, drone_radius_m: float) -> float:
        """Distance a drone's centre keeps from a person's footprint by the table: the largest
        ``min_clearance_m`` of its people plus ``drone_radius_m`` (0 with no person that has one)."""
        clearance = self.min_clearance_m[self.soft]
        return float(clearance.max()) + drone_radius_m if clearance.size and clearance.max() > 0 else 0.0

    @property
    def has_speed_limits(self) -> bool:
        return bool(np.isfinite(self.speed_limit_m_s).any())
