"""Running one planing stroke of a policy: the runner interface and a fast in-process runner.

A policy rollout (what the session asks a runner to execute) is a dict of
arrays sampled at the control period:

    t_s             (T,)    seconds from the stroke start
    position_m      (T, 3)  TCP position in the robot base frame, metres
    quaternion_wxyz (T, 4)  TCP orientation, unit quaternion, scalar first
    normal_force_n  (T,)    commanded sole-board normal force, newtons (>= 0)

A runner executes it and returns a :class:`StrokeOutcome`: the id of the
recorded episode (None when nothing was recorded), the measured arrays (same
keys), and the scale's reading of the chips in grams when a scale is attached
(None when the operator must weigh them).

:class:`SimulatedStrokeRunner` applies the commanded force profile through
``sim.planing``'s cutting model directly (no MuJoCo, no UDP): milliseconds per
stroke, for tests and simulation-side studies. The board is planed stroke
after stroke; with ``state_path`` its surface is saved after every stroke, so
a runner created again after a crash continues on the same board.
"""
from __future__ import annotations

import os
import tempfile
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from appliance.errors import UserError
from appliance.trials.boards import board_spec, typical_stroke_samples

ROLLOUT_KEYS = ("t_s", "position_m", "quaternion_wxyz", "normal_force_n")
# Where the simulated board lies in the robot base frame: the centre of its near end on the
# top face; the grain runs along +x, across is +y (a reachable spot in front of an LWR 4+).
SIMULATED_BOARD_ORIGIN_M = (0.35, 0.0, 0.10)
# A plane held sole-down: the tool z axis points down (180 degrees about base x), w x y z.
SOLE_DOWN_QUATERNION_WXYZ = (0.0, 1.0, 0.0, 0.0)
MAX_COMMANDED_FORCE_N = 200.0


class StrokeRunnerError(UserError):
    """A rollout a runner cannot execute (malformed arrays, unsafe force); the message names it."""


@dataclass
class StrokeOutcome:
    """What one executed stroke gave: the recorded episode, the measured arrays, the scale's reading.

    details: a small JSON-serialisable summary for the store (e.g. the cut's outcome).
    """
    episode_id: int | None
    measured: dict[str, np.ndarray]
    scale_reading_g: float | None
    details: dict = field(default_factory=dict)


class StrokeRunner(ABC):
    """Executes one planing stroke of a policy rollout."""

    @abstractmethod
    def run_stroke(self, policy_rollout: dict[str, np.ndarray], stroke_index: int | None = None) -> StrokeOutcome:
        """Execute the rollout (keys ROLLOUT_KEYS) and return what happened. ``stroke_index``
        (0-based, the session's count of stored strokes) lets a runner that keeps state per
        stroke start from the state the store agrees with."""


def validated_rollout(rollout: dict) -> dict[str, np.ndarray]:
    """The rollout's arrays as float arrays with checked shapes; StrokeRunnerError otherwise."""
    missing = [k for k in ROLLOUT_KEYS if k not in rollout]
    if missing:
        raise StrokeRunnerError(f"policy rollout lacks {', '.join(missing)} (needs {', '.join(ROLLOUT_KEYS)})")
    arrays = {k: np.asarray(rollout[k], dtype=float) for k in ROLLOUT_KEYS}
    count = arrays["t_s"].shape[0] if arrays["t_s"].ndim == 1 else -1
    shapes = {"t_s": (count,), "position_m": (count, 3), "quaternion_wxyz": (count, 4), "normal_force_n": (count,)}
    for key, shape in shapes.items():
        if arrays[key].shape != shape or count < 2:
            raise StrokeRunnerError(f"policy rollout {key} has shape {arrays[key].shape}, expected {shape} with T >= 2")
        if not np.all(np.isfinite(arrays[key])):
            raise StrokeRunnerError(f"policy rollout {key} contains NaN or infinite values")
    if np.any(np.diff(arrays["t_s"]) <= 0):
        raise StrokeRunnerError("policy rollout t_s must increase strictly")
    if np.any(np.abs(np.linalg.norm(arrays["quaternion_wxyz"], axis=1) - 1.0) > 1e-3):
        raise StrokeRunnerError("policy rollout quaternion_wxyz must have unit norm")
    return arrays


def simulated_demonstration(board: str, seed: int = 0, rate_hz: float = 1000.0,
                            origin_m=SIMULATED_BOARD_ORIGIN_M) -> dict[str, np.ndarray]:
    """A kinesthetic demonstration of the typical stroke on a board, in the robot base frame.

    The board's typical stroke (appliance/trials/boards.py: minimum-jerk along the grain, sin^2
    force bump) with human
    variability drawn from ``seed``: peak force within a few per cent, a slow force wobble,
    a millimetre of sideways drift and a slight tilt. Keys as a policy rollout.
    """
    rng = np.random.default_rng([seed, 0x5EED])
    t, along, typical_force = typical_stroke_samples(board_spec(board), rate_hz)
    u = t / t[-1]
    envelope = np.sin(np.pi * u) ** 2
    wobble = 0.02 * np.sin(2 * np.pi * (2.0 * u + rng.uniform()))
    force = typical_force * float(np.exp(0.03 * rng.standard_normal())) * (1.0 + wobble * envelope)
    origin = np.asarray(origin_m, dtype=float)
    position = np.column_stack([origin[0] + along,
                                origin[1] + 0.001 * rng.standard_normal() * u,
                                np.full(t.size, origin[2])])
    tilt_rad = np.deg2rad(1.0) * rng.standard_normal() * np.sin(np.pi * u)
    base = np.asarray(SOLE_DOWN_QUATERNION_WXYZ)
    about_y = np.column_stack([np.cos(tilt_rad / 2), np.zeros(t.size), np.sin(tilt_rad / 2), np.zeros(t.size)])
    quaternion = _multiply_wxyz(np.broadcast_to(base, about_y.shape), about_y)
    return {"t_s": t, "position_m": position, "quaternion_wxyz": quaternion, "normal_force_n": force}


def _multiply_wxyz(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = a.T
    bw, bx, by, bz = b.T
    return np.column_stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


class SimulatedStrokeRunner(StrokeRunner):
    """Planes a preset board with the cutting model directly; seeded and reproducible.

    board: preset "A".."D"; seed: the board's grain and every stroke's randomness (stroke i
    draws from (seed, i)); state_path: a .npz file keeping the board's surface between
    runner instances; origin_m: the board's near-end centre in the base frame (along +x).
    The commanded force is applied as the contact force (perfect force tracking), clipped to
    >= 0; a command above MAX_COMMANDED_FORCE_N is refused. The scale reads the chips with
    its resolution and noise (sim.planing.EmulatedScale).
    """

    def __init__(self, board: str, seed: int = 0, state_path: str | Path | None = None,
                 origin_m=SIMULATED_BOARD_ORIGIN_M, blade_projection_mm: float | None = None):
        from sim.planing import make_board, preset  # the emulated board: sim's facts, not the operator's

        self.board_name = preset(board).name
        self.seed = int(seed)
        self.origin_m = np.asarray(origin_m, dtype=float)
        self.blade_projection_mm = preset(board).blade_projection_mm if blade_projection_mm is None \
            else float(blade_projection_mm)
        self.board = make_board(self.board_name, seed=self.seed)
        self.strokes_done = 0
        self.state_path = None if state_path is None else Path(state_path)
        if self.state_path is not None and self.state_path.exists():
            self._load_state()

    def run_stroke(self, policy_rollout: dict[str, np.ndarray], stroke_index: int | None = None) -> StrokeOutcome:
        """``stroke_index`` is not used: this runner keeps one generation of its board (state_path)."""
        from sim.planing import EmulatedScale, cut_stroke

        arrays = validated_rollout(policy_rollout)
        commanded = arrays["normal_force_n"]
        if commanded.max() > MAX_COMMANDED_FORCE_N:
            raise StrokeRunnerError(f"policy commands {commanded.max():.0f} N normal force, above the "
                                    f"{MAX_COMMANDED_FORCE_N:.0f} N limit of a planing stroke")
        force = np.clip(commanded, 0.0, None)
        relative = arrays["position_m"] - self.origin_m
        along, across = relative[:, 0], relative[:, 1]
        speed = np.gradient(along, arrays["t_s"])
        stroke_seed = np.random.default_rng([self.seed, 1, self.strokes_done])
        result = cut_stroke(self.board, arrays["t_s"], along, across, speed, force,
                            self.blade_projection_mm, seed=stroke_seed)
        reading = EmulatedScale(seed=int(np.random.default_rng([self.seed, 2, self.strokes_done])
                                         .integers(2**31))).weigh(result)
        self.strokes_done += 1
        if self.state_path is not None:
            self._save_state()
        measured = {**arrays, "normal_force_n": force, "cutting_resistance_n": result.resistance_profile_n,
                    "depth_of_cut_mm": result.depth_profile_mm}
        details = {"simulated": True, "board": self.board_name, "stroke_number": self.strokes_done,
                   "outcome": result.outcome, "chips_mass_true_g": result.chips_mass_g,
                   "engaged_fraction": result.engaged_fraction, "mean_depth_mm": result.mean_depth_mm}
        return StrokeOutcome(episode_id=None, measured=measured, scale_reading_g=reading, details=details)

    def _save_state(self) -> None:
        self.state_path.parent.mkdir(parents=True, exist_ok=True)
        handle, temporary = tempfile.mkstemp(dir=self.state_path.parent, suffix=".npz")
        with os.fdopen(handle, "wb") as f:
            np.savez(f, surface_mm=self.board.surface_mm, strokes_done=self.strokes_done,
                     board=self.board_name, seed=self.seed)
            f.flush()
            os.fsync(f.fileno())
        os.replace(temporary, self.state_path)

    def _load_state(self) -> None:
        with np.load(self.state_path) as state:
            if str(state["board"]) != self.board_name or int(state["seed"]) != self.seed:
                raise StrokeRunnerError(f"{self.state_path} holds board {state['board']} seed {int(state['seed'])}, "
                                        f"not board {self.board_name} seed {self.seed}")
            self.board.surface_mm = np.array(state["surface_mm"], dtype=float)
            self.strokes_done = int(state["strokes_done"])
        self.board.strokes_cut = self.strokes_done
