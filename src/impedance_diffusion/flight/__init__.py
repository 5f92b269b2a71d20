"""Flight: the closed loop (backend -> safety -> controller -> backend), its log, its metrics and its outputs."""

from impedance_diffusion.flight.loop import FlightConfig, FlightResult, fly

__all__ = ["FlightConfig", "FlightResult", "fly"]
