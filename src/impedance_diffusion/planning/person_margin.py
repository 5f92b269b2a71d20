"""The margin a global plan keeps from a person (a soft obstacle).

A plan is a promise about where the swarm will fly, so it must already keep the separation the people layer
enforces in flight: the person class's ``min_clearance_m`` in the Table I parameter source (the packaged
impedance database, 0.30 m) from the drone's body to the person's footprint (surface to surface), that is
:func:`person_plan_margin_m` from the drone's centre. The A* policy and the validity check of every learned
plan inflate people by this margin (hard obstacles keep their own inflation), so a path that grazes a person
is re-sampled or refused, never flown.
"""

from __future__ import annotations

from functools import cache

from impedance_diffusion.errors import ConfigError, field_error

#: The obstacle class whose ``min_clearance_m`` a plan keeps from every soft obstacle.
PERSON_CLASS = "human"
#: Body radius of the drone (Crazyflie 2.1, as ``SimulatorConfig.drone_radius_m``), metres.
DRONE_RADIUS_M = 0.05


@cache
def person_clearance_m() -> float:
    """The person class's ``min_clearance_m`` in the packaged Table I (surface to surface), metres.

    Raises:
        ConfigError: the packaged database gives the person class no ``min_clearance_m``.
    """
    from impedance_diffusion.retrieval.database import default_database_path, default_parameter_table

    clearance_m = default_parameter_table().for_class(PERSON_CLASS).min_clearance_m
    if clearance_m is None:
        raise ConfigError(f"{default_database_path()}: classes.{PERSON_CLASS}.min_clearance_m: required")
    return clearance_m


def person_plan_margin_m() -> float:
    """Distance a plan keeps from the drone's centre to a person's footprint, metres: the person class's
    clearance plus :data:`DRONE_RADIUS_M` (0.35 m for the packaged Table I)."""
    return person_clearance_m() + DRONE_RADIUS_M


def check_person_margin(source: str, field: str, value: float) -> None:
    """Raise a ``ConfigError`` naming ``source.field`` unless ``value`` is a number >= :func:`person_plan_margin_m`."""
    margin_m = person_plan_margin_m()
    if isinstance(value, bool) or not isinstance(value, int | float) or not value >= margin_m:
        raise field_error(
            source,
            field,
            value,
            f"must be at least {margin_m:g} m (a person's clearance {person_clearance_m():g} m "
            f"plus the drone radius {DRONE_RADIUS_M:g} m)",
        )
