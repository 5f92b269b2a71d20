"""The Crazyflie 2.1 backend: a swarm file, cflib links (the ``[hardware]`` extra, imported lazily), dry runs.

See ``docs/hardware.md``. Importing this package does not import cflib.
"""

from impedance_diffusion.backends.crazyflie.backend import CrazyflieBackend, LinkLostError
from impedance_diffusion.backends.crazyflie.clock import MonotonicClock, VirtualClock
from impedance_diffusion.backends.crazyflie.preflight import PreflightError
from impedance_diffusion.backends.crazyflie.swarm_file import SwarmFile, load_swarm_file, parse_swarm_file

__all__ = [
    "CrazyflieBackend",
    "LinkLostError",
    "MonotonicClock",
    "PreflightError",
    "SwarmFile",
    "VirtualClock",
    "load_swarm_file",
    "parse_swarm_file",
]
