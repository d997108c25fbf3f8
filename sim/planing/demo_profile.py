"""A human-like planing stroke per board preset, for tests and the virtual demonstrator.

The stroke moves the blade along the grain with a minimum-jerk profile (from
``start_along_m`` over ``travel_m`` in ``duration_s``) on the board's centre
line, and presses with a smooth bump of sole-board contact normal force,
``peak_force_n * sin(pi t / T) ** 2``: light while the plane starts and stops
(the person presses the knob, then the handle), firmest in the middle.

The numbers are the emulator's choice (no recorded human strokes are public):
peak forces of 20-40 N over 1.3-1.7 s and 0.30-0.45 m, lighter on the pine
boards and on board D, which "requires much less force" (thesis 3.4.5).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from sim.planing.board import PlaningInputError, preset


@dataclasses.dataclass(frozen=True)
class DemoStrokeSpec:
    """Where, how long and how hard the typical demonstration planes a preset board."""

    start_along_m: float
    travel_m: float
    duration_s: float
    peak_force_n: float


DEMO_STROKES: dict[str, DemoStrokeSpec] = {
    "A": DemoStrokeSpec(0.06, 0.45, 1.7, 41.5),
    "B": DemoStrokeSpec(0.04, 0.30, 1.3, 22.0),
    "C": DemoStrokeSpec(0.06, 0.45, 1.7, 28.0),
    "D": DemoStrokeSpec(0.05, 0.40, 1.5, 20.0),
}


@dataclasses.dataclass(frozen=True)
class StrokeSamples:
    """A stroke sampled in time: the arrays ``cut_stroke`` takes."""

    time_s: np.ndarray
    along_m: np.ndarray
    across_m: np.ndarray
    speed_m_s: np.ndarray
    normal_force_n: np.ndarray


def demo_spec(preset_name: str) -> DemoStrokeSpec:
    """The typical demonstration of a preset ("A".."D")."""
    return DEMO_STROKES[preset(preset_name).name]


def typical_demo_force_profile(preset_name: str, t: np.ndarray | float) -> np.ndarray:
    """Sole-board normal force (N) of the typical demonstration at times ``t`` (s from the stroke start).

    Zero before the start and after the end of the stroke.
    """
    spec = demo_spec(preset_name)
    time = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(time)):
        raise PlaningInputError("t must be finite")
    phase = time / spec.duration_s
    inside = (phase > 0.0) & (phase < 1.0)
    return np.where(inside, spec.peak_force_n * np.sin(np.pi * np.clip(phase, 0.0, 1.0)) ** 2, 0.0)


def minimum_jerk(start: float, travel: float, duration_s: float,
                 time_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position (m) and speed (m/s) of a minimum-jerk move at ``time_s``."""
    u = np.clip(np.asarray(time_s, dtype=float) / duration_s, 0.0, 1.0)
    position = start + travel * (10 * u**3 - 15 * u**4 + 6 * u**5)
    speed = travel / duration_s * (30 * u**2 - 60 * u**3 + 30 * u**4)
    return position, speed


def typical_demo_stroke(preset_name: str, rate_hz: float = 1000.0,
                        normal_force_n: np.ndarray | None = None) -> StrokeSamples:
    """The typical demonstration stroke sampled at ``rate_hz``.

    ``normal_force_n`` replaces the demonstrated force profile (same length as
    the time base, ``round(duration * rate) + 1`` samples) to try another policy
    on the same motion.
    """
    spec = demo_spec(preset_name)
    if not np.isfinite(rate_hz) or rate_hz < 50.0:
        raise PlaningInputError(f"rate_hz must be at least 50, got {rate_hz!r}")
    count = int(round(spec.duration_s * rate_hz)) + 1
    time = np.arange(count) / rate_hz
    along, speed = minimum_jerk(spec.start_along_m, spec.travel_m, spec.duration_s, time)
    force = typical_demo_force_profile(preset_name, time)
    if normal_force_n is not None:
        force = np.asarray(normal_force_n, dtype=float)
        if force.shape != time.shape:
            raise PlaningInputError(f"normal_force_n has {force.size} samples, the stroke has {count}")
    return StrokeSamples(time, along, np.zeros(count), speed, force)
