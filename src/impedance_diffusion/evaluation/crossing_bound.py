"""How close walkers force a straight crossing: an offline bound on what the people layer can keep.

:func:`straight_crossing_separation_m` reads the walkers' schedules (the controller never does) and flies a
point straight from start to goal at every start time over one walking period, as fast as the speed limits
near people allow; the best start time's smallest separation says whether any straight crossing at those
speeds keeps the people layer's required separation. ``scripts/bench_people.py --feasibility`` prints it per
scene and walking speed.
"""

from __future__ import annotations

import numpy as np

from impedance_diffusion.world.polyline import polyline_length
from impedance_diffusion.world.scenario import Obstacle, Scenario


def loop_time_s(obstacle: Obstacle) -> float:
    """Time of one walk around the obstacle's loop (origin, waypoints, back to the origin), pauses left out."""
    pts = np.array([obstacle.position_at(0.0), *obstacle.motion.waypoints_m, obstacle.position_at(0.0)])
    return polyline_length(pts) / obstacle.motion.speed_m_s


def straight_crossing_separation_m(
    scenario: Scenario,
    near_speed_m_s: float,
    approach_limit_m_s: float | None = 0.6,
    limit_radius_m: float = 1.0,
    cruise_m_s: float = 1.2,
    braking_m_s2: float = 1.5,
    accel_m_s2: float = 3.0,
    dt_s: float = 0.005,
    offset_step_s: float = 0.01,
) -> float:
    """Largest smallest surface separation from the walkers of a point flying straight from start to goal.

    An offline bound that reads the walkers' schedules (the controller never does): the point leaves the
    start at ``cruise_m_s`` at each start time on a grid over one walking period and flies the straight line
    to the goal as fast as allowed: at most ``near_speed_m_s`` within ``limit_radius_m`` of a person (else
    ``cruise_m_s``), its velocity component towards each person at most ``approach_limit_m_s`` within the
    radius and ``sqrt(limit^2 + 2 braking (d - radius))`` outside it (None: no approach limit), speeding up
    at ``accel_m_s2``. Returns the best start time's smallest centre-to-footprint distance (m): below the
    people layer's required separation, no straight crossing at these speeds keeps it.
    """
    walkers = [o for o in scenario.obstacles if o.motion is not None]
    if not walkers:
        return float("inf")
    start, goal = np.asarray(scenario.start_m, float), np.asarray(scenario.goal_m, float)
    length = float(np.hypot(*(goal - start)))
    u = (goal - start) / length
    period = max(loop_time_s(o) for o in walkers)
    horizon = period + length / min(near_speed_m_s, approach_limit_m_s or near_speed_m_s) * 4.0
    times = np.arange(0.0, horizon, dt_s)
    xy = np.array([[o.position_at(float(t)) for t in times] for o in walkers])  # (P, T, 2)
    radius = np.array([o.bounding_radius_m() for o in walkers])
    best = -np.inf
    for t0 in np.arange(0.0, period, offset_step_s):
        k, s_m, v, low = int(round(t0 / dt_s)), 0.0, cruise_m_s, np.inf
        while s_m < length and k < len(times):
            rel = start + u * s_m - xy[:, k]  # (P, 2) person -> point
            r = np.hypot(rel[:, 0], rel[:, 1])
            d = r - radius
            low = min(low, float(d.min()))
            if low <= best:
                break
            cap = near_speed_m_s if (d < limit_radius_m).any() else cruise_m_s
            if approach_limit_m_s is not None:
                towards = -(rel @ u) / np.maximum(r, 1e-9)  # approach speed per unit speed
                ramp = np.sqrt(approach_limit_m_s**2 + 2 * braking_m_s2 * np.maximum(d - limit_radius_m, 0.0))
                lim = np.where(towards > 1e-9, ramp / np.maximum(towards, 1e-9), np.inf)
                cap = min(cap, float(lim.min()))
            v = min(cap, v + accel_m_s2 * dt_s)
            s_m += v * dt_s
            k += 1
        best = max(best, low)
    return float(best)


def space_time_person_gap_m(
    scenario: Scenario,
    speed_m_s: float = 1.2,
    time_limit_s: float = 60.0,
    cell_m: float = 0.025,
    reach_cells: int = 3,
    goal_tolerance_m: float = 0.10,
    drone_radius_m: float = 0.05,
) -> float:
    """Largest smallest body gap to a person that any drone keeps from the scenario's start to its goal.

    An offline bound that reads the walkers' schedules (the controller never does). A point with the drone's
    radius moves on a grid of ``cell_m`` cells, at most ``speed_m_s``, along any path, waiting wherever it
    likes; it stays inside the arena and clear of every obstacle that is not a person, and it is done once it
    is within ``goal_tolerance_m`` of the goal before ``time_limit_s``. The answer is the largest, over all such
    trips, of the smallest gap between its body and a person's footprint (standing or walking), found on the
    grid by the widest-path sweep of the leader's space-time plan
    (:func:`~impedance_diffusion.control.people.space_time.widest_step`), one step of ``reach_cells *
    cell_m / speed_m_s`` seconds at a time, with nothing capped.

    A drone has an acceleration limit and a formation to keep, and the walkers are sampled once a step, so a
    flown drone does no better than this to within the grid (half a cell): below the 0.30 m the people layer
    asks for, no flight of the scene keeps it, however it is controlled. ``inf`` when nobody is in the scene.
    """
    from impedance_diffusion.control.people.space_time import PlanGrid, SpaceTimePlanner, widest_step
    from impedance_diffusion.world.obstacle_field import ObstacleField

    people = [o for o in scenario.obstacles if o.kind == "human"]
    if not people:
        return float("inf")
    others = tuple(o for o in scenario.obstacles if o.kind != "human")
    field_ = ObstacleField(others) if others else None
    config = PlanGrid(
        cell_m=cell_m, reach_cells=reach_cells, speed_m_s=speed_m_s, obstacle_clearance_m=drone_radius_m
    )
    grid = SpaceTimePlanner(
        (scenario.arena.width_m, scenario.arena.height_m),
        None if field_ is None else (lambda p: field_.query(p)[0].min(axis=1)),
        np.asarray(scenario.goal_m, float),
        goal_tolerance_m,
        config,
    )
    radius = np.array([o.radius_m for o in people])
    reach = grid.reach

    def gaps(t_s: float) -> np.ndarray:
        return grid.gaps_m(np.array([[o.position_at(t_s) for o in people]]), radius, drone_radius_m)[0]

    best = np.full(grid.blocked.shape, -np.inf)
    start = grid.cell_of(np.asarray(scenario.start_m, float))
    best[start] = gaps(0.0)[start]
    answer = float(best[grid.goal].max())
    for n in range(1, int(time_limit_s / config.step_s) + 1):
        best = widest_step(best, gaps(n * config.step_s), reach)
        answer = max(answer, float(best[grid.goal].max()))
    return answer
