"""The error of the planing emulation: a request the emulator cannot serve."""
from __future__ import annotations


class PlaningEmulationError(ValueError):
    """A planing request the emulator cannot serve (no board in the scene, bad argument); names the problem."""
