"""A planed board's surface on disk: the surface, the strokes cut and the stroke generator's
state as one .npz, written atomically (fsynced), restored into the same preset and seed."""
from __future__ import annotations

import ast
import io
import os
import tempfile
from pathlib import Path

import numpy as np

from sim.planing import Board
from sim.planing_errors import PlaningEmulationError


def board_surface_bytes(board: Board) -> bytes:
    """The board's surface, stroke count and stroke generator as .npz bytes."""
    buffer = io.BytesIO()
    np.savez(buffer, surface_mm=board.surface_mm, strokes_cut=board.strokes_cut, board=board.name,
             seed=board.seed, stroke_rng=np.array(str(board.stroke_rng.bit_generator.state)))
    return buffer.getvalue()


def write_atomically(path: str | os.PathLike, data: bytes) -> None:
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=target.parent, suffix=".npz")
    with os.fdopen(handle, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(temporary, target)


def save_board_surface(board: Board, path: str | os.PathLike) -> None:
    """Write the board's surface and stroke count to ``path`` (.npz) atomically (fsynced)."""
    write_atomically(path, board_surface_bytes(board))


def load_board_surface(board: Board, path: str | os.PathLike) -> None:
    """Restore a surface saved by ``save_board_surface`` into ``board`` (same preset and seed)."""
    with np.load(path) as state:
        if str(state["board"]) != board.name or int(state["seed"]) != board.seed:
            raise PlaningEmulationError(f"{path} holds board {state['board']} seed {int(state['seed'])}, "
                                        f"not board {board.name} seed {board.seed}")
        surface = np.array(state["surface_mm"], dtype=float)
        if surface.shape != board.surface_mm.shape:
            raise PlaningEmulationError(f"{path}: surface shape {surface.shape} differs from the board's")
        board.surface_mm = surface
        board.strokes_cut = int(state["strokes_cut"])
        board.stroke_rng.bit_generator.state = ast.literal_eval(str(state["stroke_rng"]))
