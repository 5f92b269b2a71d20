"""The people model a control step reads: the obstacles' tracks (velocity, walkers, lanes) and gap acceptance.

:class:`PeopleModel` holds the one :class:`~impedance_diffusion.control.people.tracks.ObstacleTracks` the
step's view feeds (each obstacle's velocity, whether it walks, its lane with the ends of its walk, its top
speed, the lane's memory and one prediction) and each drone's gap-acceptance state
(:mod:`~impedance_diffusion.control.people.gap_acceptance`), which reads the same tracks.
"""

from __future__ import annotations

from impedance_diffusion.control.drone import DroneModel
from impedance_diffusion.control.people.gap_acceptance import GapAcceptance
from impedance_diffusion.control.people.tracks import ObstacleTracks
from impedance_diffusion.control.people.yielding import PeopleConfig


class PeopleModel:
    """The tracks of O obstacles and the gap acceptance of a swarm of ``num_drones``.

    Attributes:
        tracks: the obstacles' tracks (fed by the step's view).
        gaps: gap acceptance (each drone's crossing state; it reads ``tracks``).
    """

    def __init__(
        self, tracks: ObstacleTracks, num_drones: int, config: PeopleConfig, drone: DroneModel | None = None
    ) -> None:
        self.config, self.tracks = config, tracks
        accel = (drone or DroneModel()).braking_m_s2
        self.gaps = GapAcceptance(tracks, num_drones, config.gap_acceptance, accel)

    def reset(self) -> None:
        self.gaps.reset()
