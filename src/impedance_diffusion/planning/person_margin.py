"""The margin a global plan keeps from a person (a soft obstacle).

A plan is a promise about where the swarm will fly, so it must already keep the separation the people layer
enforces in flight: the person class's ``min_clearance_m`` in the Table I parameter source (the packaged
impedance database, 0.30 m) from the drone's body to the person's footprint (surface to surface), that is
:func:`person_plan_margin_m` from the drone's centre. The A* policy and the validity check of every learned
plan inflate people by this margin (hard obstacles keep their own inflation), so a path that grazes a person
is re-sampled or refused, never flown. So are ``unknown`` obstacles (``Obstacle.keeps_person_margin``): what
perception could not name may be a person, and the controller flies past it with the most cautious, soft,
parameter set, as past a person; a plan that kept only the hard inflation there promised a route the
controller would not fly.
"""

from __future__ import annotations

from functools import cache

from impedance_diffusion.errors import field_error

#: The obstacle class whose ``min_clearance_m`` a plan keeps from every soft obstacle.
PERSON_CLASS = "human"
#: Body radius of the drone (Crazyflie 2.1, as ``SimulatorConfig.drone_radius_m``), metres.
DRONE_RADIUS_M = 0.05


#: The Table I parameter source: the packaged impedance database (``retrieval.database`` parses all of it; the
#: plan reads this one value from the same file, as planning sits beside retrieval, not on it).
DATABASE_FILE = "impedance_database.yaml"


@cache
def person_clearance_m() -> float:
    """The person class's ``min_clearance_m`` in the packaged Table I (surface to surface), metres.

    Raises:
        ConfigError: the packaged database gives the person class no ``min_clearance_m`` > 0 (names the file,
            the field and the value).
    """
    from impedance_diffusion.assets import data_file
    from impedance_diffusion.validation import check_positive
    from impedance_diffusion.yaml_io import read_yaml

    path = data_file(DATABASE_FILE)
    classes = read_yaml(path, what="impedance database").get("classes")
    for i, entry in enumerate(classes if isinstance(classes, list) else []):
        if isinstance(entry, dict) and entry.get("name") == PERSON_CLASS:
            return check_positive(str(path), f"classes[{i}].min_clearance_m", entry.get("min_clearance_m"))
    raise field_error(str(path), "classes", PERSON_CLASS, "the person class is missing")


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
