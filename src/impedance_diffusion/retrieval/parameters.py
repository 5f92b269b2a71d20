"""Per-class impedance parameters (the paper's Table I) and the table the swarm controller reads.

An :class:`ImpedanceParameters` holds the values stored for one obstacle class: the drone--drone
(formation) virtual link, the drone--obstacle virtual link and the three path parameters. A
:class:`ParameterTable` maps class names to them and falls back to a conservative set for any class it
does not know, so a controller never has to special-case an unrecognised obstacle.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

from impedance_diffusion.errors import field_error
from impedance_diffusion.validation import (
    check_bool,
    check_fields,
    check_instance,
    check_positive,
    config_to_dict,
)

UNKNOWN_CLASS = "unknown"
"""Class name reported when retrieval cannot identify an obstacle; it maps to the conservative set."""


@dataclass(frozen=True)
class LinkImpedance:
    """A virtual mass--spring--damper link ``m z'' + d z' + k z = F``.

    Attributes:
        mass_kg: virtual mass ``m`` in kg, > 0.
        stiffness_n_per_m: virtual stiffness ``k`` in N/m, > 0.
        damping_ns_per_m: virtual damping ``d`` in N s/m, > 0.
    """

    mass_kg: float
    stiffness_n_per_m: float
    damping_ns_per_m: float

    def __post_init__(self) -> None:
        check_fields(self, check_positive, ("mass_kg", "stiffness_n_per_m", "damping_ns_per_m"))

    @property
    def damping_ratio(self) -> float:
        """Damping ratio ``d / (2 sqrt(k m))`` of the link (dimensionless)."""
        return self.damping_ns_per_m / (2.0 * math.sqrt(self.stiffness_n_per_m * self.mass_kg))

    @property
    def natural_frequency_rad_s(self) -> float:
        """Undamped natural frequency ``sqrt(k / m)`` in rad/s."""
        return math.sqrt(self.stiffness_n_per_m / self.mass_kg)


@dataclass(frozen=True)
class ImpedanceParameters:
    """Everything the controller needs for one obstacle class.

    Attributes:
        drone_drone: formation link between the leader and each follower (Table I, drone--drone rows).
        drone_obstacle: follower--obstacle interaction link (Table I, drone--obstacle rows).
        separation_distance_m: follower circle radius ``R`` around the leader, metres, > 0.
        obstacle_deflection_m: radius around the obstacle inside which the interaction is active, metres.
        global_path_tolerance_m: a waypoint counts as reached within this distance, metres.
        soft: True for soft obstacles (humans): the controller switches the formation link near them.
        max_speed_near_m_s: speed limit of every drone within ``speed_limit_radius_m`` of an obstacle of the
            class, m/s (None: no limit; the paper observed about 0.6 near people, 1.0-1.2 near hard
            obstacles).
        speed_limit_radius_m: influence radius of that limit, surface distance in metres (given together with
            ``max_speed_near_m_s``).
        min_clearance_m: smallest surface-to-surface distance a drone keeps from an obstacle of the class,
            metres, > 0 (None: no class-specific minimum; people: 0.30). The global plan keeps it too
            (:mod:`impedance_diffusion.planning.person_margin`).
    """

    drone_drone: LinkImpedance
    drone_obstacle: LinkImpedance
    separation_distance_m: float
    obstacle_deflection_m: float
    global_path_tolerance_m: float
    soft: bool = False
    max_speed_near_m_s: float | None = None
    speed_limit_radius_m: float | None = None
    min_clearance_m: float | None = None

    def __post_init__(self) -> None:
        check_fields(self, check_instance, ("drone_drone", "drone_obstacle"), LinkImpedance)
        check_fields(
            self,
            check_positive,
            ("separation_distance_m", "obstacle_deflection_m", "global_path_tolerance_m"),
        )
        check_fields(self, check_bool, ("soft",))
        limits = (self.max_speed_near_m_s, self.speed_limit_radius_m)
        if (limits[0] is None) != (limits[1] is None):
            raise field_error(
                "ImpedanceParameters",
                "speed_limit_radius_m",
                self.speed_limit_radius_m,
                "max_speed_near_m_s and speed_limit_radius_m are given together",
            )
        if limits[0] is not None:
            check_fields(self, check_positive, ("max_speed_near_m_s", "speed_limit_radius_m"))
        if self.min_clearance_m is not None:
            check_fields(self, check_positive, ("min_clearance_m",))

    def to_dict(self) -> dict[str, object]:
        """The parameters as a JSON/YAML-ready mapping (the database file's layout; absent limits omitted)."""
        return {k: v for k, v in config_to_dict(self).items() if v is not None}


def most_cautious(params: Mapping[str, ImpedanceParameters]) -> ImpedanceParameters:
    """The conservative set used for unknown obstacles, derived from every known class.

    Rule (chosen so that an unidentified obstacle is treated at least as carefully as any known one):

    * ``obstacle_deflection_m``, ``separation_distance_m``, ``global_path_tolerance_m``: the largest value
      of any class (react earliest, keep followers furthest apart, do not force the leader onto waypoints
      next to an obstacle of unknown extent).
    * ``drone_obstacle`` mass, stiffness and damping: each the largest of any class (the strongest
      push-away force for a given penetration, penetration rate and acceleration).
    * ``drone_drone``: the whole link of the most compliant class (lowest stiffness, ties broken by the
      larger mass, then by name). It is taken as one validated triple rather than elementwise, because an
      elementwise mix such as m = 5, k = 7, d = 3 is far less damped than any validated link.
    * ``soft``: True, so the controller applies the soft-obstacle (human) behaviour: the obstacle may be a
      person.
    * ``max_speed_near_m_s`` / ``speed_limit_radius_m``: the slowest limit of any class, with the widest
      radius of any class (none when no class has a limit).
    * ``min_clearance_m``: the largest of any class (none when no class has one).

    For the paper's Table I this gives drone--drone (5 kg, 1 N/m, 2 Ns/m) (the human link), drone--obstacle
    (1.2 kg, 16 N/m, 5.5 Ns/m), separation 0.55 m, deflection 1.2 m, tolerance 0.5 m.

    Args:
        params: class name -> parameters; at least one class.

    Returns:
        The conservative :class:`ImpedanceParameters`.
    """
    if not params:
        raise field_error("ImpedanceParameters", "classes", {}, "at least one class is needed")
    values = list(params.values())
    compliant_name = min(
        params, key=lambda n: (params[n].drone_drone.stiffness_n_per_m, -params[n].drone_drone.mass_kg, n)
    )
    return ImpedanceParameters(
        drone_drone=params[compliant_name].drone_drone,
        drone_obstacle=LinkImpedance(
            mass_kg=max(p.drone_obstacle.mass_kg for p in values),
            stiffness_n_per_m=max(p.drone_obstacle.stiffness_n_per_m for p in values),
            damping_ns_per_m=max(p.drone_obstacle.damping_ns_per_m for p in values),
        ),
        separation_distance_m=max(p.separation_distance_m for p in values),
        obstacle_deflection_m=max(p.obstacle_deflection_m for p in values),
        global_path_tolerance_m=max(p.global_path_tolerance_m for p in values),
        soft=True,
        min_clearance_m=max((p.min_clearance_m for p in values if p.min_clearance_m is not None), default=None),
        **_most_cautious_speed_limit(values),
    )


def _most_cautious_speed_limit(values: list[ImpedanceParameters]) -> dict[str, float]:
    """The slowest speed limit of any class with the widest influence radius (nothing if no class has one)."""
    limited = [p for p in values if p.max_speed_near_m_s is not None]
    if not limited:
        return {}
    return {
        "max_speed_near_m_s": min(p.max_speed_near_m_s for p in limited),
        "speed_limit_radius_m": max(p.speed_limit_radius_m for p in limited),
    }


class ParameterTable(Mapping[str, ImpedanceParameters]):
    """Immutable mapping ``class name -> ImpedanceParameters`` with a conservative fallback.

    Args:
        params: class name -> parameters. Names are lower-case; ``"unknown"`` is reserved.
        conservative: parameters for unknown classes; derived with :func:`most_cautious` when None.
        version: version string of the database the table came from (for logs and reports).
    """

    def __init__(
        self,
        params: Mapping[str, ImpedanceParameters],
        conservative: ImpedanceParameters | None = None,
        version: str = "",
    ) -> None:
        table: dict[str, ImpedanceParameters] = {}
        for name, value in params.items():
            if not isinstance(name, str) or not name or name != name.strip().lower():
                raise field_error(
                    "ParameterTable", "classes", name, "class names must be non-empty lower-case"
                )
            if name == UNKNOWN_CLASS:
                raise field_error("ParameterTable", "classes", name, "the name 'unknown' is reserved")
            if not isinstance(value, ImpedanceParameters):
                raise field_error("ParameterTable", f"classes.{name}", value, "must be ImpedanceParameters")
            table[name] = value
        self._params = table
        self._conservative = conservative if conservative is not None else most_cautious(table)
        self.version = version

    @property
    def conservative(self) -> ImpedanceParameters:
        """The parameters used for unknown obstacles."""
        return self._conservative

    @property
    def classes(self) -> tuple[str, ...]:
        """Known class names, in database order."""
        return tuple(self._params)

    def for_class(self, name: str) -> ImpedanceParameters:
        """Parameters of ``name`` (case and surrounding blanks ignored), the conservative set if unknown."""
        return self._params.get(name.strip().lower(), self._conservative)

    def for_obstacle(self, obstacle_name: str, class_name: str) -> ImpedanceParameters:
        """Parameters of one tracked obstacle: the table knows classes only, so ``for_class(class_name)``."""
        return self.for_class(class_name)

    def is_known(self, name: str) -> bool:
        """Whether ``name`` (case and blanks ignored) is a class of the table."""
        return name.strip().lower() in self._params

    def __getitem__(self, name: str) -> ImpedanceParameters:
        return self._params[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._params)

    def __len__(self) -> int:
        return len(self._params)

    def __repr__(self) -> str:
        return f"ParameterTable(version={self.version!r}, classes={list(self._params)})"
