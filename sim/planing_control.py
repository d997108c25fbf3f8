"""The client side of the emulator's planing ops (sim/planing_emulation.py serves them)."""
from __future__ import annotations


class PlaningControl:
    """Client side of the planing ops, over a sim.control.EmulatorControl."""

    def __init__(self, control) -> None:
        self.control = control

    def begin(self, board: str, seed: int = 0, **options) -> dict:
        """Arm a stroke (options: stroke_seed, blade_projection_mm, lane_across_m, fresh_board, state_path)."""
        return self.control.call("planing_begin", board=board, seed=int(seed), **options)

    def end(self) -> dict:
        """End the stroke (if still going) and return its result summary (chips_mass_g, outcome, ...)."""
        return self.control.call("planing_end")

    def scale_read_g(self) -> float:
        return float(self.control.call("scale_read"))

    def board_state(self, board: str | None = None, seed: int | None = None) -> dict:
        args = {} if board is None else {"board": board, "seed": int(seed or 0)}
        return self.control.call("board_state", **args)

    def save_board(self, path: str) -> str:
        return self.control.call("board_save", path=str(path))
