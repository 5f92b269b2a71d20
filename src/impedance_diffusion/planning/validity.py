"""Plan validity: is a candidate path one the planner can stand behind?

Two tests, both in the pixels of the image the planner was given:

* the **minimum probability** along the candidate's route: a learned planner's route is extracted from its
  own path-probability map, and extraction always joins start and goal; where the map has a gap (the model
  found no way round a wall) the route crosses pixels the model itself rated off-path, so a low minimum
  means "no way found";
* an **exact segment-cell collision check** against an occupancy estimate (a scenario's inflated occupancy,
  a benchmark grid, the perceived free space): every grid cell each path segment touches
  (:func:`segment_cells`, a closed-set supercover traversal, not point sampling) must be free, so a wall one
  cell thick is never jumped over.

Pixel convention (``planning.base``): pixel ``(u, v)`` = (column, row) has its centre at integer coordinates;
cell ``[row, col]`` covers ``u`` in ``[col - 0.5, col + 0.5]`` and ``v`` in ``[row - 0.5, row + 0.5]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from impedance_diffusion.errors import ImpedanceDiffusionError, InputError
from impedance_diffusion.validation import check_choice, check_int, check_optional, check_range

FALLBACKS = ("astar",)
#: Chosen on the validation split (docs/benchmarks-history.md): the selected plans' minimum route probabilities have an
#: empty band between 0.03 and 0.23 there; 0.1 lies inside it.
DEFAULT_MIN_PROBABILITY = 0.1


#: Confidence calibration, fitted on the first 400 samples of the validation split (selected plans planned
#: without an occupancy estimate): minimum route probability (bin medians) -> share of those plans with no
#: sample within 0.10 m of an obstacle, made monotone (pool adjacent violators); linear in between, anchored at
#: (1, 1): a route the model rates 1 everywhere is taken as certain.
CONFIDENCE_KNOTS_MIN_P = (0.0076, 0.382, 0.771, 0.824, 0.868, 1.0)
CONFIDENCE_KNOTS_FREE = (0.143, 0.500, 0.798, 0.833, 0.902, 1.0)


def calibrated_confidence(min_probability: float) -> float:
    """The calibrated confidence in [0, 1] of a plan whose route's minimum probability is ``min_probability``:
    the validation split's collision-free rate of plans like it (:data:`CONFIDENCE_KNOTS_MIN_P`)."""
    return float(np.interp(min_probability, CONFIDENCE_KNOTS_MIN_P, CONFIDENCE_KNOTS_FREE))


class InvalidPlanError(ImpedanceDiffusionError):
    """A plan marked invalid (``Plan.valid`` False) was about to be flown."""


@dataclass(frozen=True)
class ValidityConfig:
    """How candidates are judged and how many may be sampled.

    Attributes:
        min_probability: a candidate whose route passes a pixel of probability below this is invalid
            (0 disables the test); in [0, 1).
        max_candidates: budget of candidates per query; when none of the first ``num_candidates`` is valid,
            more are sampled (in rounds of ``num_candidates``) until one is valid or this many were tried.
            A query stops at its first valid candidate, so the budget costs only the queries still without
            one. 32: on the first 400 validation samples 15, 13 and 10 plans stay invalid with 16, 32 and 64
            candidates (docs/benchmarks-history.md); an invalid query then takes about twice as long as with 16.
        fallback: ``"astar"``: when no candidate is valid and an occupancy estimate exists, the plan is A* on
            it (labelled ``planner = "astar"``, ``info["fallback"] = "astar"``); None: the plan stays invalid.
    """

    min_probability: float = DEFAULT_MIN_PROBABILITY
    max_candidates: int = 32
    fallback: str | None = None

    def __post_init__(self) -> None:
        src = "ValidityConfig"
        check_range(src, "min_probability", self.min_probability, 0.0, 1.0, high_open=True)
        check_int(src, "max_candidates", self.max_candidates, 1, 256)
        check_optional(check_choice, src, "fallback", self.fallback, FALLBACKS)


@dataclass(frozen=True)
class PlanValidity:
    """Verdict on one candidate path.

    Attributes:
        valid: True when every test passed.
        failure_reason: None when valid, else a one-line reason.
        min_probability: smallest path probability along the route, in [0, 1] (1 for exact planners).
        collides: True / False from the segment-cell check, None when no occupancy was given.
    """

    valid: bool
    failure_reason: str | None
    min_probability: float
    collides: bool | None


def segment_cells(p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """Every grid cell the closed segment ``p0``-``p1`` touches (supercover, corners and edges included).

    Args:
        p0: (2,) start ``(u, v)`` in pixels.
        p1: (2,) end ``(u, v)`` in pixels.

    Returns:
        (M, 2) int64 cells ``(row, col)``, possibly outside any particular grid; M >= 1.
    """
    x0, y0 = float(p0[0]) + 0.5, float(p0[1]) + 0.5  # cell c spans [c, c + 1] in these coordinates
    x1, y1 = float(p1[0]) + 0.5, float(p1[1]) + 0.5
    if not np.all(np.isfinite([x0, y0, x1, y1])):
        raise InputError("segment end points must be finite")
    xmin, xmax = min(x0, x1), max(x0, x1)
    cells = []
    for col in range(int(np.ceil(xmin - 1.0)), int(np.floor(xmax)) + 1):
        lo, hi = max(float(col), xmin), min(float(col + 1), xmax)
        if x1 == x0:
            ya, yb = y0, y1
        else:
            ya = y0 + (lo - x0) * (y1 - y0) / (x1 - x0)
            yb = y0 + (hi - x0) * (y1 - y0) / (x1 - x0)
        ylo, yhi = min(ya, yb), max(ya, yb)
        for row in range(int(np.ceil(ylo - 1.0)), int(np.floor(yhi)) + 1):
            cells.append((row, col))
    return np.asarray(cells, dtype=np.int64).reshape(-1, 2)


def path_cells(path_px: np.ndarray) -> np.ndarray:
    """(M, 2) unique cells ``(row, col)`` touched by an (N, 2) polyline in pixels (N >= 1)."""
    pts = np.asarray(path_px, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0:
        raise InputError("path has no points")
    if len(pts) == 1:
        pts = np.stack([pts[0], pts[0]])
    return np.unique(
        np.concatenate([segment_cells(a, b) for a, b in zip(pts[:-1], pts[1:], strict=True)]), axis=0
    )


def path_collides(path_px: np.ndarray, occupied: np.ndarray) -> bool:
    """True when the polyline touches a blocked cell of ``occupied`` (H, W) bool, or leaves the grid."""
    occ = np.asarray(occupied, dtype=bool)
    if occ.ndim != 2:
        raise InputError(f"occupancy must be a 2-D grid, got shape {occ.shape}")
    cells = path_cells(path_px)
    inside = (
        (cells[:, 0] >= 0) & (cells[:, 0] < occ.shape[0]) & (cells[:, 1] >= 0) & (cells[:, 1] < occ.shape[1])
    )
    if not inside.all():
        return True
    return bool(occ[cells[:, 0], cells[:, 1]].any())


#: An endpoint (start or goal) this close to the free cells of an occupancy estimate, pixels, may leave its
#: blocked cells: the estimate's inflation halo round an obstacle next to a mission's start or goal.
ENDPOINT_RELEASE_PX = 3.0


def release_endpoints(
    occupancy: np.ndarray, endpoints_px: np.ndarray, max_radius_px: float = ENDPOINT_RELEASE_PX
) -> np.ndarray:
    """The occupancy estimate with a way out of each endpoint that lies in a blocked cell.

    A start or goal inside the estimate's inflation (closer to an obstacle than the estimate's margin, which
    a user's goal may well be) would make every path to it "collide" and A* refuse it. For such an endpoint
    the blocked cells within ``r`` of it are freed, ``r`` = the distance from its cell to the nearest free
    cell (centre to centre), so that the shortest way out is open and no cell farther away. An endpoint more
    than ``max_radius_px`` from any free cell lies inside an obstacle: its cells stay blocked.

    Args:
        occupancy: (H, W) bool, True = blocked.
        endpoints_px: (K, 2) points ``(u, v)`` in the grid's pixels.
        max_radius_px: the farthest release, pixels.

    Returns:
        (H, W) bool: ``occupancy`` itself when no endpoint is blocked, else a released copy.
    """
    occ = np.asarray(occupancy, dtype=bool)
    h, w = occ.shape
    free_rc = None
    out = occ
    for u, v in np.asarray(endpoints_px, dtype=np.float64).reshape(-1, 2):
        row, col = int(np.clip(np.rint(v), 0, h - 1)), int(np.clip(np.rint(u), 0, w - 1))
        if not occ[row, col]:
            continue
        if free_rc is None:
            free_rc = np.argwhere(~occ)
            if len(free_rc) == 0:
                return occ
        dist = np.hypot(free_rc[:, 0] - row, free_rc[:, 1] - col)
        radius = float(dist.min())
        if radius > max_radius_px:
            continue
        rows, cols = np.ogrid[:h, :w]
        disc = (rows - row) ** 2 + (cols - col) ** 2 <= radius**2 + 1e-9
        out = out & ~disc
    return out


def route_min_probability(probability: np.ndarray, route_px: np.ndarray, reach_px: int = 1) -> float:
    """Smallest model support along an (M, 2) integer pixel route ``(u, v)`` on an (H, W) probability map.

    The support at a route pixel is the largest probability within ``reach_px`` pixels of it (a square
    window): a route pushed one pixel off the model's thin line (round an occupied cell) keeps its support,
    a route across a gap in the line (a wall the model found no way round) does not.
    """
    route = np.asarray(route_px, dtype=np.int64).reshape(-1, 2)
    p = np.asarray(probability, dtype=np.float64)
    support = square_max_filter(p, int(reach_px)) if reach_px > 0 else p
    return float(np.min(support[route[:, 1], route[:, 0]]))


def square_max_filter(values: np.ndarray, reach_px: int) -> np.ndarray:
    """(H, W) largest value within ``reach_px`` pixels (a (2r+1)^2 square), edges extended; in numpy, so a
    plan process does not import scipy.ndimage for it (about 0.2 s)."""
    padded = np.pad(values, reach_px, mode="edge")
    side = 2 * reach_px + 1
    return np.lib.stride_tricks.sliding_window_view(padded, (side, side)).max(axis=(-2, -1))


def judge(
    path_px: np.ndarray, min_probability: float, occupancy: np.ndarray | None, config: ValidityConfig
) -> PlanValidity:
    """The verdict on one candidate.

    Args:
        path_px: (N, 2) candidate path in the occupancy grid's pixels.
        min_probability: smallest probability along its route (1 for exact planners).
        occupancy: (H, W) bool occupancy estimate, True = blocked, or None (only the probability test).
        config: thresholds.
    """
    collides = None if occupancy is None else path_collides(path_px, occupancy)
    if collides:
        reason = "the path crosses an occupied cell of the occupancy estimate"
    elif min_probability < config.min_probability:
        reason = (
            f"the planner found no way: probability along the route falls to {min_probability:.3g} "
            f"(< {config.min_probability:g})"
        )
    else:
        reason = None
    return PlanValidity(reason is None, reason, float(min_probability), collides)


#: Obstacle inflation of the occupancy estimate built from a scenario, metres (drone radius plus margin).
ESTIMATE_INFLATE_M = 0.10


def occupancy_estimate(
    scenario, camera, inflate_m: float = ESTIMATE_INFLATE_M, person_margin_m: float | None = None
) -> np.ndarray:
    """(H, W) bool occupancy estimate of a scenario in ``camera``'s pixels, conservative for exact checks.

    A pixel is blocked when any point of it may lie within ``inflate_m`` of an obstacle (or off the arena),
    or within ``person_margin_m`` of a person or an unrecognised obstacle: its centre's clearance is below that margin
    plus half the pixel's diagonal. So a path that touches only free cells (:func:`path_collides` False)
    keeps ``inflate_m`` from every obstacle and ``person_margin_m`` from every person everywhere along it.

    Args:
        scenario: the scene (:class:`~impedance_diffusion.world.scenario.Scenario`).
        camera: the planning image's camera.
        inflate_m: clearance the path needs, metres.
        person_margin_m: clearance the path needs from a person, metres (drone centre to footprint); None:
            the person class's separation in Table I plus the drone radius
            (:func:`~impedance_diffusion.planning.person_margin.person_plan_margin_m`, 0.35 m); at or below
            ``inflate_m`` people are inflated like every other obstacle (0: no person margin).
    """
    from impedance_diffusion.planning.person_margin import person_plan_margin_m
    from impedance_diffusion.world.camera import local_metres_per_pixel
    from impedance_diffusion.world.render import occupancy_grid

    person_margin_m = person_plan_margin_m() if person_margin_m is None else person_margin_m
    pixel_m = float(np.max(local_metres_per_pixel(camera)))
    # occupancy_grid adds half a pixel side; half the diagonal needs (sqrt 2 - 1) / 2 pixel more
    diagonal_m = 0.5 * (np.sqrt(2.0) - 1.0) * pixel_m
    return occupancy_grid(
        scenario, camera, inflate_m + diagonal_m, person_margin_m=person_margin_m + diagonal_m
    )


def occupancy_estimates(scenario, camera) -> tuple[np.ndarray, np.ndarray | None]:
    """The estimate a plan must keep (people's margin included) and, when the scene has a person, the one
    the diffusion planner judges its model's route on (no person margin; see ``route_occupancies`` of
    :meth:`~impedance_diffusion.planning.diffusion.planner.DiffusionPlanner.plan_batch`), else None."""
    occupancy = occupancy_estimate(scenario, camera)
    if not any(o.keeps_person_margin for o in scenario.obstacles):
        return occupancy, None
    return occupancy, occupancy_estimate(scenario, camera, person_margin_m=0.0)


def plan_with_occupancy(
    planner,
    image: np.ndarray,
    start_px,
    goal_px,
    occupancy: np.ndarray | None,
    route_occupancy: np.ndarray | None = None,
):
    """``planner.plan(image, start_px, goal_px)``, giving it ``occupancy`` (and ``route_occupancy``, see
    :func:`occupancy_estimates`) when it takes an occupancy estimate (``accepts_occupancy``; the A* policy and
    other planners plan as before)."""
    if occupancy is not None and getattr(planner, "accepts_occupancy", False):
        return planner.plan(image, start_px, goal_px, occupancy=occupancy, route_occupancy=route_occupancy)
    return planner.plan(image, start_px, goal_px)
