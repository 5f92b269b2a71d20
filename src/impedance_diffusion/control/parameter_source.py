"""What the swarm controller reads about obstacles: the parameter source protocol and its values.

Two implementations: :class:`impedance_diffusion.retrieval.parameters.ParameterTable` (by class, from the
database) and :class:`impedance_diffusion.semantics.association.PerceivedParameters` (per obstacle, from
perception). The controller asks :meth:`ParameterSource.for_obstacle` once per tracked obstacle and
:meth:`ParameterSource.for_class` for its default and hard-set classes; it reads nothing else.
"""

from __future__ import annotations

from typing import Protocol


class LinkLike(Protocol):
    """A virtual mass--spring--damper link (e.g. ``retrieval.parameters.LinkImpedance``)."""

    @property
    def mass_kg(self) -> float: ...

    @property
    def stiffness_n_per_m(self) -> float: ...

    @property
    def damping_ns_per_m(self) -> float: ...


class ParametersLike(Protocol):
    """One obstacle's impedance parameters (e.g. ``retrieval.parameters.ImpedanceParameters``).

    ``soft`` marks obstacles (humans) near which a follower's formation link switches to the obstacle
    class's own drone--drone link.
    """

    @property
    def drone_drone(self) -> LinkLike: ...

    @property
    def drone_obstacle(self) -> LinkLike: ...

    @property
    def separation_distance_m(self) -> float: ...

    @property
    def obstacle_deflection_m(self) -> float: ...

    @property
    def global_path_tolerance_m(self) -> float: ...

    @property
    def soft(self) -> bool: ...

    @property
    def max_speed_near_m_s(self) -> float | None:
        """Speed limit of a drone near the obstacle (m/s; None: no limit)."""
        ...

    @property
    def speed_limit_radius_m(self) -> float | None:
        """Surface distance within which that limit holds (m; None with no limit)."""
        ...

    @property
    def min_clearance_m(self) -> float | None:
        """Smallest surface-to-surface distance a drone keeps from the obstacle (m; None: none of its own)."""
        ...


class ParameterSource(Protocol):
    """Maps obstacles and obstacle classes to their parameters."""

    def for_class(self, name: str) -> ParametersLike:
        """Parameters of the class ``name`` (a conservative set when the class is unknown)."""
        ...

    def for_obstacle(self, obstacle_name: str, class_name: str) -> ParametersLike:
        """Parameters of the tracked obstacle ``obstacle_name`` whose scenario class is ``class_name``.

        A source that knows obstacles only by class returns ``for_class(class_name)``; one built from
        perception returns what was perceived for that obstacle, whatever the scenario says.
        """
        ...
