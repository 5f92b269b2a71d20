"""What the FPV planners share: the one diffusion planner that draws each leg, and its settings."""

from __future__ import annotations

from impedance_diffusion.planning.diffusion.planner import DiffusionPlanner


class LegPlannerSettings:
    """Validity and sampler settings read from (and validity written to) the leg planner ``leg_planner``."""

    leg_planner: DiffusionPlanner

    @property
    def validity(self):
        """The legs' validity settings."""
        return self.leg_planner.validity

    @validity.setter
    def validity(self, value) -> None:
        self.leg_planner.validity = value

    @property
    def sampler(self):
        """The legs' sampler settings."""
        return self.leg_planner.sampler
