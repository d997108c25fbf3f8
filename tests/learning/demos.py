"""Synthetic demonstrations shared by the learning tests (start and end at rest)."""
import numpy as np


def minimum_jerk(u: np.ndarray) -> np.ndarray:
    return 10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5


def reaching_with_force(duration_s: float = 2.0, n_samples: int = 1001):
    """(times, positions (T, 4)): x, y, z in metres and a normal force in newtons that starts
    and ends at 0 N (start = goal for that dimension)."""
    t = np.linspace(0.0, duration_s, n_samples)
    s = minimum_jerk(t / duration_s)
    positions = np.column_stack([0.4 + 0.1 * np.sin(2 * np.pi * s) + 0.3 * s,
                                 -0.2 + 0.2 * s ** 2,
                                 0.3 + 0.05 * np.cos(3 * s),
                                 -30.0 * np.sin(np.pi * s) ** 2])
    return t, positions


def planing_stroke(duration_s: float = 3.0, n_samples: int = 1501):
    """(times, positions (T, 2)): a planing-like stroke: approach, press while pushing along
    the board, lift. Dimension 0: position along the board (m); 1: normal force (N)."""
    t = np.linspace(0.0, duration_s, n_samples)
    s = minimum_jerk(t / duration_s)
    along = 0.45 * s
    press = 1.0 / (1.0 + np.exp(-(t - 0.2 * duration_s) * 12)) - 1.0 / (1.0 + np.exp(-(t - 0.8 * duration_s) * 12))
    force = -40.0 * press * (1 + 0.1 * np.sin(2 * np.pi * t / duration_s))
    force = force - np.linspace(force[0], force[-1], n_samples)
    return t, np.column_stack([along, force])
