"""`impdiff`, the command line: a thin layer that parses arguments into configs and calls the library."""

from impedance_diffusion.cli.main import main

__all__ = ["main"]
