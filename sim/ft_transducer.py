"""What the emulated Mini45 transducer feels, shared by the emulated ATI devices.

``MeasuredWrench`` turns a true wrench (N, Nm, sensor frame; from a
``WrenchSource``, e.g. the MuJoCo force/torque sensor) into what the gauges
measure:

    measured = true + offset + drift_per_kelvin * (T - T_ref) + noise

Noise (1 sigma, per reading, HARDWARE.md 3): 0.02 N Fx/Fy, 0.05 N Fz,
0.5 mNm torques. Temperature: a warm-up of 2 K with a 10 min time constant
from 25 degC unless set; drift coefficients give 0.1-0.4 N per 10 min.
"""
from __future__ import annotations

import math
import time
from typing import Callable, Sequence

import numpy as np

WrenchSource = Callable[[], np.ndarray]

MINI45_NOISE_STD = np.array([0.02, 0.02, 0.05, 0.0005, 0.0005, 0.0005])  # N, Nm (1 sigma)
DEFAULT_OFFSET = np.array([2.4, -1.7, 5.2, 0.031, -0.022, 0.014])  # zero offset, N / Nm
DEFAULT_DRIFT_PER_KELVIN = np.array([0.15, -0.12, 0.30, 0.002, 0.0015, -0.001])  # N/K, Nm/K


class MeasuredWrench:
    """What the transducer feels: true wrench + zero offset + thermal drift + noise (N, Nm).

    ``temperature_c`` None follows the warm-up model
    T = T_ref + warmup_kelvin * (1 - exp(-t / warmup_time_constant_s));
    set a number to hold the temperature.
    """

    def __init__(
        self,
        wrench_source: WrenchSource,
        *,
        noise_std: Sequence[float] = MINI45_NOISE_STD,
        offset: Sequence[float] = DEFAULT_OFFSET,
        drift_per_kelvin: Sequence[float] = DEFAULT_DRIFT_PER_KELVIN,
        reference_temperature_c: float = 25.0,
        warmup_kelvin: float = 2.0,
        warmup_time_constant_s: float = 600.0,
        seed: int = 0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.wrench_source = wrench_source
        self.noise_std = np.asarray(noise_std, dtype=float)
        self.offset = np.asarray(offset, dtype=float)
        self.drift_per_kelvin = np.asarray(drift_per_kelvin, dtype=float)
        self.reference_temperature_c = reference_temperature_c
        self.warmup_kelvin = warmup_kelvin
        self.warmup_time_constant_s = warmup_time_constant_s
        self.temperature_c: float | None = None
        self._rng = np.random.default_rng(seed)
        self._clock = clock
        self._t0 = clock()

    def current_temperature_c(self) -> float:
        if self.temperature_c is not None:
            return self.temperature_c
        elapsed = self._clock() - self._t0
        return self.reference_temperature_c + self.warmup_kelvin * (1.0 - math.exp(-elapsed / self.warmup_time_constant_s))

    def sample(self) -> np.ndarray:
        """One reading (6,) N / Nm in the sensor frame."""
        measured = np.asarray(self.wrench_source(), dtype=float) + self.offset
        measured += self.drift_per_kelvin * (self.current_temperature_c() - self.reference_temperature_c)
        measured += self.noise_std * self._rng.standard_normal(6)
        return measured


def constant_wrench(wrench: Sequence[float]) -> WrenchSource:
    value = np.asarray(wrench, dtype=float)
    if value.shape != (6,):
        raise ValueError(f"a wrench has 6 components [fx fy fz tx ty tz], got {value.shape}")
    return lambda: value
