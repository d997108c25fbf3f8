"""An emulated lab scale that weighs the chips of the last stroke, for unattended emulator sessions.

A reading is the chips mass plus Gaussian noise (``noise_g``, one standard
deviation), rounded to the scale's resolution and never below zero, as a
0.01 g laboratory balance shows it. The noise is drawn once per load, when
it is placed (a balance shows one settled value for what lies on its pan),
from the scale's own seeded generator or from the seed given with the load
(the emulator gives each stroke's chips the stroke's seed), so however often
a reading is asked for, a session is reproducible given its seeds.
"""
from __future__ import annotations

import math

import numpy as np

from sim.planing.board import PlaningInputError
from sim.planing.cutting import StrokeResult


class EmulatedScale:
    """A balance with ``resolution_g`` steps, ``noise_g`` reading noise and ``capacity_g`` maximum load."""

    def __init__(self, resolution_g: float = 0.01, noise_g: float = 0.005, seed: int = 0,
                 capacity_g: float = 200.0) -> None:
        for label, value in (("resolution_g", resolution_g), ("capacity_g", capacity_g)):
            if not math.isfinite(value) or value <= 0.0:
                raise PlaningInputError(f"scale {label} must be a positive finite number, got {value!r}")
        if not math.isfinite(noise_g) or noise_g < 0.0:
            raise PlaningInputError(f"scale noise_g must be finite and >= 0, got {noise_g!r}")
        self.resolution_g = float(resolution_g)
        self.noise_g = float(noise_g)
        self.capacity_g = float(capacity_g)
        self._rng = np.random.default_rng(seed)
        self._load_g: float | None = None
        self._settled_g = 0.0  # the load plus its noise, drawn when it was placed
        self.last_reading_g: float | None = None

    def place(self, chips: StrokeResult | float, noise_seed=None) -> None:
        """Put the chips of a stroke (its ``StrokeResult`` or a mass in grams) on the pan;
        ``noise_seed`` (anything numpy's default_rng takes) draws the reading's noise
        instead of the scale's own generator."""
        mass = chips.chips_mass_g if isinstance(chips, StrokeResult) else float(chips)
        if not math.isfinite(mass) or mass < 0.0:
            raise PlaningInputError(f"chips mass must be finite and >= 0 g, got {mass!r}")
        if mass > self.capacity_g:
            raise PlaningInputError(f"{mass:.2f} g exceeds the scale's capacity of {self.capacity_g:g} g")
        self._load_g = mass
        rng = self._rng if noise_seed is None else np.random.default_rng(noise_seed)
        self._settled_g = mass + self.noise_g * float(rng.standard_normal())

    def read_g(self) -> float:
        """The reading (g) of what lies on the pan; PlaningInputError if nothing was placed."""
        if self._load_g is None:
            raise PlaningInputError("nothing on the scale: place the chips of a stroke first")
        steps = round(max(self._settled_g, 0.0) / self.resolution_g)
        # Round the step count, then format through the resolution's decimals so
        # 0.29 stays 0.29 rather than 0.29000000000000004.
        decimals = max(0, -math.floor(math.log10(self.resolution_g)) + 1)
        self.last_reading_g = round(steps * self.resolution_g, decimals)
        return self.last_reading_g

    def weigh(self, chips: StrokeResult | float) -> float:
        """Place the chips of the last stroke and read the scale once (g)."""
        self.place(chips)
        return self.read_g()

    def clear(self) -> None:
        """Empty the pan."""
        self._load_g = None
