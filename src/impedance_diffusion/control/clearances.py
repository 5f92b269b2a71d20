"""The safety margins the controller keeps, each one knob read by every stage that keeps it.

One physical margin is one field here, however many stages keep it: the follower targets' clearance from
obstacle surfaces and walls (the safety projection, and whether the moving obstacles' look-ahead positions
are kept clear of too), and the goal slots' clearances from obstacles, walls and the lanes people walk (the
free slots, and the formation's orientation at the goal).
"""

from __future__ import annotations

from dataclasses import dataclass

from impedance_diffusion.validation import check_fields, check_non_negative


@dataclass(frozen=True)
class Clearances:
    """Safety margins, all surface distances in metres.

    Attributes:
        obstacle_m: follower targets are projected out to this distance from every obstacle surface and from
            the arena walls; moving obstacles are also kept clear of at their position the drone's tracking
            lag ahead (0 = off, the paper's literal step); default 0.15.
        slot_m: a goal slot keeps this far from every obstacle surface (above ``obstacle_m``, so the
            projections leave it where it is); default 0.20.
        wall_m: a goal slot keeps this far from the arena walls; default 0.15.
        lane_m: a goal slot (and the formation's orientation at the goal) keeps this far from every known
            walker's lane (surface distance of the footprint swept along it); default 0.45.
        person_extra_m: follower targets keep a person's protective separation (the parameter table's
            ``min_clearance_m``, Table I's 0.30 m, plus the drone's radius) plus this from every person standing
            still: the drone trails its target, and a target exactly on the
            separation let the drone in by 0.01-0.02 m. Goal slots and escape paths count those people larger by
            the same amount over ``obstacle_m``; where the projection leaves a target no room (a follower
            between a person and a pole), ``obstacle_m`` is kept instead. A walker is kept ``obstacle_m`` here
            and its separation by the people layer's yields (by prediction): keeping it here too held followers
            at the edges of walkers' lanes (``docs/benchmarks.md``). With ``obstacle_m`` 0 it is off; default
            0.03.
    """

    obstacle_m: float = 0.15
    slot_m: float = 0.20
    wall_m: float = 0.15
    lane_m: float = 0.45
    person_extra_m: float = 0.03

    def __post_init__(self) -> None:
        check_fields(self, check_non_negative, ("obstacle_m", "slot_m", "wall_m", "lane_m", "person_extra_m"))
