"""The boards an operator names: what the appliance is told about a board (task data).

A session is run "on board A": the operator picks a board by its name and
the appliance knows, from this table, what the operator knows of it: the
wood, its nominal size (length along the grain x width across), its
moisture, the blade projection the operator sets for it, and the typical
stroke a person planes on it (where it starts along the board, how far and
how long it runs, how hard it presses at its peak). Nothing here says where
the board lies: on a real robot the board registration finds that
(appliance/trials/board_registration.py), and the nominal size only bounds
the search for its edges.

The boards are those of the thesis' Table 3.1 (58 x 26, 38 x 20, 58 x 25,
49 x 10 cm; the first number is the length along the grain, see
sim/planing/board.py). The emulated lab (sim/planing) clamps physical
boards of the same names; their true surface, grain and size are the
emulator's own facts, which the appliance never reads on a real robot
(tests/trials/test_boards.py checks that the two tables name the same
boards). The typical strokes are the lab's practice: light at the start
and the end, firmest in the middle (``peak_force_n sin^2(pi t / T)``),
minimum-jerk along the grain on the board's centre line.

Units: metres, seconds, newtons, per cent, millimetres where named.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from appliance.errors import UserError


class UnknownBoard(UserError):
    """A board name that is not in the table; the message lists the known ones."""


@dataclass(frozen=True)
class TypicalStroke:
    """The stroke a person planes on the board: from ``start_along_m`` (from the near end)
    over ``travel_m`` along the grain in ``duration_s``, pressing ``peak_force_n`` at its middle."""

    start_along_m: float
    travel_m: float
    duration_s: float
    peak_force_n: float


@dataclass(frozen=True)
class BoardSpec:
    """What the operator knows of a board before it is clamped."""

    name: str
    wood: str
    length_m: float  # along the grain
    width_m: float  # across
    moisture_pct: float
    blade_projection_mm: float  # the iron's projection below the sole the operator sets for this board
    stroke: TypicalStroke


BOARDS: dict[str, BoardSpec] = {
    "A": BoardSpec("A", "Douglas fir", 0.58, 0.26, 12.0, 0.120, TypicalStroke(0.06, 0.45, 1.7, 41.5)),
    "B": BoardSpec("B", "Scots pine", 0.38, 0.20, 11.0, 0.057, TypicalStroke(0.04, 0.30, 1.3, 22.0)),
    "C": BoardSpec("C", "Douglas fir", 0.58, 0.25, 13.0, 0.057, TypicalStroke(0.06, 0.45, 1.7, 28.0)),
    "D": BoardSpec("D", "Scots pine", 0.49, 0.10, 10.0, 0.029, TypicalStroke(0.05, 0.40, 1.5, 20.0)),
}


def board_spec(name: str) -> BoardSpec:
    """The board named ``name`` (case-insensitive); UnknownBoard for any other name."""
    try:
        return BOARDS[name.strip().upper()]
    except (KeyError, AttributeError):
        raise UnknownBoard(f"unknown board {name!r}: choose one of {', '.join(BOARDS)}") from None


def typical_stroke_samples(spec: BoardSpec, rate_hz: float = 1000.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The typical stroke of ``spec`` sampled at ``rate_hz``: (t_s, along_m from the near end,
    normal_force_n), ``round(duration * rate) + 1`` samples."""
    if not np.isfinite(rate_hz) or rate_hz < 50.0:
        raise UserError(f"rate_hz must be at least 50, got {rate_hz!r}")
    stroke = spec.stroke
    t = np.arange(int(round(stroke.duration_s * rate_hz)) + 1) / rate_hz
    u = np.clip(t / stroke.duration_s, 0.0, 1.0)
    along = stroke.start_along_m + stroke.travel_m * (10 * u**3 - 15 * u**4 + 6 * u**5)
    inside = (u > 0.0) & (u < 1.0)
    force = np.where(inside, stroke.peak_force_n * np.sin(np.pi * u) ** 2, 0.0)
    return t, along, force
