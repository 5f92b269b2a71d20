"""A mission's start and goal against the obstacles of the world it is planned in.

:func:`check_points_clear` refuses a start or goal inside an obstacle before anything is planned: one line
naming the point and the obstacle, where sampling a plan would only end, much later, in "plan invalid".
:func:`invalid_plan_hint` is what to tell the operator of a plan that came out invalid: flying it anyway
(``--allow-invalid``) is never suggested when the start or goal lies within a person's margin.
"""

from __future__ import annotations

import numpy as np

from impedance_diffusion.errors import InputError
from impedance_diffusion.planning.person_margin import person_plan_margin_m
from impedance_diffusion.world.scenario import Obstacle, Scenario


def _describe(obstacle: Obstacle) -> str:
    return f"obstacle {obstacle.name} ({'a person' if obstacle.is_soft else obstacle.kind})"


def _distances_m(world: Scenario, point: tuple[float, float]) -> list[tuple[float, Obstacle]]:
    """(surface distance in metres, obstacle) for every obstacle at time 0, nearest first."""
    xy = np.asarray(point, float).reshape(1, 2)
    return sorted(((float(o.signed_distance_m(xy)[0]), o) for o in world.obstacles), key=lambda d: d[0])


def check_points_clear(
    world: Scenario,
    start_m: tuple[float, float],
    goal_m: tuple[float, float],
    clearance_m: float = 0.0,
) -> None:
    """Refuse a start or goal inside an obstacle (or closer than ``clearance_m`` to one).

    Scenario files already keep their start and goal
    :data:`~impedance_diffusion.world.scenario_fields.START_GOAL_CLEARANCE_M` from every obstacle; a
    perceived world's footprints are estimates, so by default only a point inside one is refused.

    Args:
        world: the world the mission is planned in (perceived or given), obstacles where they are at time 0.
        start_m, goal_m: (x, y) metres.
        clearance_m: the smallest surface distance a start or goal keeps, metres (0: outside the footprint).

    Raises:
        InputError: one line naming the point, its coordinates and the nearest offending obstacle.
    """
    for name, point in (("start", start_m), ("goal", goal_m)):
        distances = _distances_m(world, point)
        if not distances or distances[0][0] >= clearance_m:
            continue
        dist_m, obstacle = distances[0]
        where = f"({point[0]:g}, {point[1]:g}) m"
        if dist_m < 0.0:
            raise InputError(f"{name} {where} is inside {_describe(obstacle)}: choose a {name} outside it")
        raise InputError(
            f"{name} {where} is {dist_m:.2f} m from {_describe(obstacle)}, inside the {clearance_m:g} m a drone "
            f"needs: choose a {name} farther from it"
        )


def invalid_plan_hint(
    world: Scenario | None, start_m: tuple[float, float], goal_m: tuple[float, float]
) -> str:
    """What to do about an invalid plan: move a start or goal that lies within a person's margin (a person's
    or an unrecognised obstacle's), else the ``--allow-invalid`` option (nothing of the kind near either end)."""
    if world is not None:
        margin_m = person_plan_margin_m()
        for name, point in (("start", start_m), ("goal", goal_m)):
            near = [(d, o) for d, o in _distances_m(world, point) if o.keeps_person_margin and d < margin_m]
            if near:
                dist_m, person = near[0]
                return (
                    f"the {name} is {max(dist_m, 0.0):.2f} m from {_describe(person)}, closer than the "
                    f"{margin_m:g} m a plan keeps: move the {name} away from it"
                )
    return "--allow-invalid flies it"
