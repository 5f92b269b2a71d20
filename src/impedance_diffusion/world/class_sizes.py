"""The physical size range of each obstacle class: what the scene generators draw, what perception expects.

Every random scene (:func:`impedance_diffusion.scenes.sampling.random_obstacle`: the top-view, floor-plan and
photoreal worlds) draws its obstacles' sizes from these ranges, so they are also the sizes the detector was
trained to call by their class. :func:`largest_footprint_m` turns them into the largest floor footprint a class
has, as its longer and shorter extent: perception calls a detection ``unknown`` when its footprint does not fit
(:mod:`impedance_diffusion.semantics.world`).
"""

from __future__ import annotations

#: Disc radius of cylinders (poles, pillars), metres.
CYLINDER_RADIUS_M = (0.06, 0.20)
#: Footprint radius of a person seen from above (shoulders), metres.
HUMAN_RADIUS_M = (0.22, 0.28)
#: Side of a chair's seat footprint, metres; the other side is this times :data:`CHAIR_ASPECT`.
CHAIR_SIDE_M = (0.40, 0.55)
#: Ratio of a chair footprint's second side to its first.
CHAIR_ASPECT = (0.9, 1.1)
#: Length (along the push direction) and width of a trolley, metres.
TROLLEY_LENGTH_M = (0.6, 1.0)
TROLLEY_WIDTH_M = (0.4, 0.6)
#: Clear opening between a gate's posts and the posts' radius, metres.
GATE_OPENING_M = (0.6, 1.0)
GATE_POST_RADIUS_M = (0.04, 0.07)


def largest_footprint_m(kind: str) -> tuple[float, float] | None:
    """The longer and shorter extent (m) of the largest floor footprint an obstacle of ``kind`` has.

    A disc's extents are its diameter; a chair's or trolley's its sides; a gate's are from the outer edge of
    one post to the other's and a post's diameter. None for kinds without a size range (walls, ``unknown``,
    classes that are no scenario kind).
    """
    if kind == "cylinder":
        return 2 * CYLINDER_RADIUS_M[1], 2 * CYLINDER_RADIUS_M[1]
    if kind == "human":
        return 2 * HUMAN_RADIUS_M[1], 2 * HUMAN_RADIUS_M[1]
    if kind == "chair":
        return CHAIR_SIDE_M[1] * CHAIR_ASPECT[1], CHAIR_SIDE_M[1]
    if kind == "trolley":
        return TROLLEY_LENGTH_M[1], TROLLEY_WIDTH_M[1]
    if kind == "gate":
        return GATE_OPENING_M[1] + 2 * GATE_POST_RADIUS_M[1], 2 * GATE_POST_RADIUS_M[1]
    return None
