"""People who move: the obstacles' tracks, the people model, the yield and speed-limit laws, their stages.

:mod:`.tracks` holds each obstacle's track (velocity, walkers, lanes, one prediction), :mod:`.model` the one
people model a step reads, :mod:`.yielding` the laws (closest approach, TTC repulsion, yielding, per-class
speed limits), :mod:`.stages` the people stages of the leader's and the followers' chains.
"""

from impedance_diffusion.control.people.yielding import (
    PeopleConfig,
    choose_safe_velocity,
    clamp_steps,
    closest_approach,
    limit_approach_speed,
    predicted_separation_m,
    speed_cap_m_s,
    stopping_trajectories_m,
    ttc_repulsion,
    yield_candidates,
)

__all__ = [
    "PeopleConfig",
    "choose_safe_velocity",
    "clamp_steps",
    "closest_approach",
    "limit_approach_speed",
    "predicted_separation_m",
    "speed_cap_m_s",
    "stopping_trajectories_m",
    "ttc_repulsion",
    "yield_candidates",
]
