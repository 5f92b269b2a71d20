"""Class plausibility by size: does a detection's footprint fit the physical size range of its class?

The detector sees appearance; the footprint step measures size. A 1.0 x 0.7 m dark crate may look enough like
a trolley to be called one, but no trolley is 0.7 m wide (:mod:`impedance_diffusion.world.class_sizes`), so
perception calls it ``unknown`` (:func:`impedance_diffusion.semantics.world.perceive_world`).

A footprint from an overhead camera is its base grown outward by the object's *lean*: a point ``h`` above
the floor at a distance ``r`` from the camera's nadir is seen ``r h / (H - h)`` farther out (camera height
``H``). The largest footprint a chair or trolley may show is therefore its largest base
(:func:`largest_footprint_m`) plus the fit's error (``margin_m``) plus the lean of an object of the class's
typical height, split between the footprint's long and short side by the angle between its long axis and the
direction to the nadir (:data:`LEANING_KINDS`); other classes are allowed their largest base and the margin.
An orthographic view or a plane homography has no nadir and shows no lean.

A learned footprint (:mod:`impedance_diffusion.perception.footprint_model`) is meant to be the base alone,
but the segmenter still marks the lowest part of what stands on it: on held-out photoreal frames a chair's
fitted footprint is a median 0.11 m (a person's 0.02 m, with a tail to 0.17 m) longer than its base. Its check
therefore allows the lean of a lower height, the same for every class (``lean_height_m``); poles get none, as
the segmenter marks a pole's base within a few centimetres whatever its height, and a "pole" larger than a
pole is clutter.
"""

from __future__ import annotations

import math

from impedance_diffusion.semantics.footprints import Component, fit_box, fit_disc
from impedance_diffusion.world.class_sizes import largest_footprint_m
from impedance_diffusion.world.scenario import DEFAULT_SIZES_M

#: Classes whose footprint is fitted as a disc (area-equivalent radius).
DISC_KINDS = frozenset({"cylinder", "human"})
#: Classes allowed their lean: their footprint is the box fitted to the whole image component, which covers
#: the lean. A disc or a gate's two posts fitted to a leaning component would leave its base uncovered, so
#: such a component larger than the class is an ``unknown`` box that covers it.
LEANING_KINDS = frozenset({"chair", "trolley"})


def camera_position_m(camera) -> tuple[float, float, float] | None:
    """``camera``'s optical centre in the arena frame (``x``, ``y``, height), metres; None for cameras without one.

    Calibrated and fisheye cameras have a ``position_m``; the straight-down pinhole a ``centre_m`` (its nadir)
    and a ``height_m``; an orthographic view or a homography has none.
    """
    if hasattr(camera, "position_m"):
        x, y, z = camera.position_m
        return float(x), float(y), float(z)
    if hasattr(camera, "centre_m") and hasattr(camera, "height_m"):
        return float(camera.centre_m[0]), float(camera.centre_m[1]), float(camera.height_m)
    return None


def lean_m(camera, point_m: tuple[float, float], height_m: float) -> tuple[float, float]:
    """How far past its base the top of an object ``height_m`` tall at ``point_m`` is seen, and in which direction.

    Returns:
        The lean on the floor (m; 0 for a camera without a position, infinite for one no higher than the
        object) and the direction from the nadir to the object (radians in the arena frame).
    """
    position = camera_position_m(camera)
    if position is None:
        return 0.0, 0.0
    x, y, camera_height_m = position
    dx, dy = point_m[0] - x, point_m[1] - y
    if camera_height_m <= height_m:
        return math.inf, math.atan2(dy, dx)
    return math.hypot(dx, dy) * height_m / (camera_height_m - height_m), math.atan2(dy, dx)


def fits_class_size(
    kind: str, component: Component, camera, margin_m: float, lean_height_m: float | None = None
) -> bool:
    """Whether ``component``, seen by ``camera``, is small enough to be an obstacle of class ``kind``.

    Args:
        kind: the detected class (a scenario kind; kinds without a size range, walls and ``unknown``, fit).
        component: the footprint's image component (metres on the floor).
        camera: the camera that took the image (its position gives the lean; see the module docstring).
        margin_m: the fit's error allowed on each side, metres.
        lean_height_m: None: the footprint is the whole image component, and the classes of
            :data:`LEANING_KINDS` are allowed the lean of their typical height, the others none; a height
            (m): the footprint is a learned base, and every class but ``cylinder`` is allowed the lean of this
            height (at most its typical one).
    """
    largest = largest_footprint_m(kind)
    if largest is None:
        return True
    if lean_height_m is None:
        height_m = DEFAULT_SIZES_M[kind]["height_m"] if kind in LEANING_KINDS else 0.0
    else:
        height_m = 0.0 if kind == "cylinder" else min(lean_height_m, DEFAULT_SIZES_M[kind]["height_m"])
    centre = tuple(component.centroid_m)
    lean, towards_rad = (
        lean_m(camera, (float(centre[0]), float(centre[1])), height_m) if height_m > 0 else (0.0, 0.0)
    )
    if not math.isfinite(lean):
        return True
    if kind in DISC_KINDS:
        return 2 * fit_disc(component).radius_m <= largest[0] + margin_m + lean
    box = fit_box(component)  # a gate: post edge to post edge, and a post's diameter
    angle = towards_rad - box.yaw_rad
    long_ok = box.length_m <= largest[0] + margin_m + lean * abs(math.cos(angle))
    short_ok = box.width_m <= largest[1] + margin_m + lean * abs(math.sin(angle))
    return bool(long_ok and short_ok)
