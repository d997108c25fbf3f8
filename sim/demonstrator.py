"""A virtual demonstrator for kinesthetic teaching in the emulator.

With the link in TEACH mode (gravity compensation, zero stiffness) the
``ScriptedDemonstrator`` guides the emulated plane like a person, through
the emulator's control channel, with its hands on the "knob" and the
"handle" sites:

1. carries the plane over the start of the stroke and sets it down;
2. planes one stroke forward along the grain: it presses on the knob at the
   start, on both in the middle and on the handle at the end, the total
   pressing force a ``sin^2`` bump like sim/planing's typical demonstration
   of the board (demo_profile.py), and pushes forward on the handle to follow
   a minimum-jerk travel;
3. lifts the plane off the board; the emulator's cutting model ends the
   stroke there (sim/planing_emulation.py), and the chips lie on the scale.

A person plans a stroke and then runs it with a springy arm. The
``ScriptedDemonstrator`` (the planner, in any process) reads where the plane
is, plans the whole demonstration as a programme of phases (moves, holds,
the stroke; each with its stiffness, pressing force and duration in
simulated seconds) and sends it once (``hand_programme``). ``EmulatedHand``
(inside the emulator, every cycle) runs it on the emulator's clock: it
pushes knob and handle toward the phase's target, holds the plane's
orientation with a torque at the handle, and closes the person's slow loop
every ``PLANNER_PERIOD_S`` of simulated time (it integrates the along-grain
lag into a harder push, as a person does when the plane bites). Then it
lets go. Nothing of the demonstration depends on when the planner's
requests arrive or how fast the emulator runs: in lockstep the same seed
gives the same stroke, bit for bit. The planner only waits until the
programme's end (``wait_for_s``: the appliance lets that much emulator
time pass; by default it polls the hand's state), checking that the arm
stays in teach mode.

``EmulatedHand`` and the shapes both sides use (minimum-jerk travel, the
knob's share of the pressing force) are sim/emulated_hand.py's; their users
import them from here as before.

Human variability (seeded): peak force, duration, travel, the knob-to-handle
hand-over, a slow wobble of the pressing force and a few millimetres of
sideways offset.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from sim.emulated_hand import (
    STROKE_STIFFNESS_N_M,
    TURN_SPEED_RAD_S,
    EmulatedHand,
    HandCommandError,
    knob_share,
    minimum_jerk,
    rotation_vector,
)
from sim.planing import demo_spec, preset
from sim.planing_emulation import PlaningControl

#: The planned carry's stiffness (N/m) along the grain, across it and in height (the stroke's:
#: sim/emulated_hand.py STROKE_STIFFNESS_N_M), and the carry's clearance, times and speed.
CARRY_STIFFNESS_N_M = (2000.0, 2000.0, 2000.0)
CARRY_CLEARANCE_M = 0.02
SET_DOWN_S = 0.5
SETTLE_S = 0.2
LIFT_HEIGHT_M = 0.05
LIFT_S = 0.5
CARRY_SPEED_M_S = 0.2
DEMONSTRATION_POLL_S = 0.01  # how often (wall clock) the planner looks at the hand while it waits
TURN_FROM_RAD = 0.05  # a plane turned further than this from level is turned back during the carry


class DemonstratorError(RuntimeError):
    """The demonstration could not be carried out (emulator not answering, too slow); names the reason."""


# ----- the person: the plan ------------------------------------------------------------------


@dataclass(frozen=True)
class HumanVariation:
    """One person's take on the typical stroke (multipliers and offsets drawn from the seed)."""

    peak_force_factor: float
    duration_factor: float
    travel_factor: float
    handover_shift: float  # moves the knob -> handle hand-over earlier (<0) or later (>0), in stroke fractions
    wobble_amplitude: float
    wobble_phase: float
    across_offset_m: float

    @classmethod
    def draw(cls, seed: int) -> "HumanVariation":
        rng = np.random.default_rng([int(seed), 0xDE30])
        return cls(
            peak_force_factor=float(np.exp(0.06 * rng.standard_normal())),
            duration_factor=float(np.exp(0.06 * rng.standard_normal())),
            travel_factor=float(np.clip(1.0 + 0.03 * rng.standard_normal(), 0.93, 1.05)),
            handover_shift=float(np.clip(0.06 * rng.standard_normal(), -0.12, 0.12)),
            wobble_amplitude=float(rng.uniform(0.02, 0.06)),
            wobble_phase=float(rng.uniform(0.0, 2.0 * math.pi)),
            across_offset_m=float(np.clip(0.003 * rng.standard_normal(), -0.008, 0.008)),
        )


class ScriptedDemonstrator:
    """Demonstrates one planing stroke on ``board`` ("A".."D") through ``control`` (sim.control.EmulatorControl).

    ``seed`` draws the human variability; ``board_seed`` names the emulator's
    board (grain); ``cut``: arm the cutting model for the stroke (chips on the
    scale). The link must be in TEACH mode while ``run`` runs; ``in_teach()``,
    asked whenever the planner looks at the hand, ends the demonstration
    (DemonstratorError, the hand lets go) once the arm left it, so the hand
    never pushes a holding arm for long. ``wait_for_s(seconds)``: let the
    emulator run that many simulated seconds and return (what an appliance
    holding the lockstep clock gives); None polls the hand every
    ``DEMONSTRATION_POLL_S`` until the programme is done. ``timeout_s``: wall
    clock, a failure (DemonstratorError) when passed.
    """

    def __init__(self, control, board: str, seed: int = 0, *, board_seed: int = 0, cut: bool = True,
                 timeout_s: float = 120.0, in_teach: Callable[[], bool] | None = None,
                 wait_for_s: Callable[[float], None] | None = None) -> None:
        self.control = control
        self.board = preset(board).name
        self.spec = demo_spec(self.board)
        self.seed = int(seed)
        self.board_seed = int(board_seed)
        self.cut = cut
        self.timeout_s = float(timeout_s)
        self.in_teach = in_teach
        self.wait_for_s = wait_for_s
        self.variation = HumanVariation.draw(self.seed)
        self.planing = PlaningControl(control)

    def run(self, progress: Callable[[str, float], None] | None = None) -> dict:
        """Carry, set down, plane one stroke, lift; returns a summary (times on the simulated clock, s).

        ``progress(phase, fraction)`` is called whenever the planner looks at
        the hand (phases: carry, set down, settle, stroke, lift, done).
        """
        report = progress or (lambda phase, fraction: None)
        deadline = time.monotonic() + self.timeout_s
        try:
            return self._demonstrate(report, deadline)
        finally:
            self._release()

    def plan(self, board_state: dict, tcp_m: np.ndarray, tcp_rot: np.ndarray | None = None) -> dict:
        """The ``hand_programme`` request of the demonstration from the plane at ``tcp_m`` (m, world),
        turned as ``tcp_rot`` (3x3, world; None: level), on the board of ``board_state``
        (sim.planing_emulation board state). A plane turned away from level is turned back while it
        is carried, no faster than ``TURN_SPEED_RAD_S`` (the carry lasts as long as that takes)."""
        near_end = np.asarray(board_state["near_end_world_m"], dtype=float)
        along = np.asarray(board_state["along_axis"], dtype=float)
        up = np.asarray(board_state["up_axis"], dtype=float)
        across = np.cross(up, along)
        spec, var = self.spec, self.variation
        start = near_end + spec.start_along_m * along + var.across_offset_m * across
        travel = spec.travel_m * var.travel_factor
        level = np.column_stack([np.cross(along, up), along, up])  # tool axes: toe along the grain, z up
        carry = _list(_axis_stiffness(CARRY_STIFFNESS_N_M, along, across, up))
        stroke = _list(_axis_stiffness(STROKE_STIFFNESS_N_M, along, across, up))
        here = np.asarray(tcp_m, dtype=float)
        above = start + CARRY_CLEARANCE_M * up
        raised = here + max(0.0, float((above - here) @ up)) * up
        seat = start - 0.002 * up  # just below the surface: the plane sits on the board pressing lightly

        def move(name, offset, stiffness, duration_s=None, begin="previous"):
            distance = float(np.linalg.norm(offset))
            duration = duration_s if duration_s is not None else max(0.3, 1.875 * distance / CARRY_SPEED_M_S)
            return {"name": name, "kind": "move", "start": begin, "offset_m": _list(offset),
                    "stiffness_n_m": stiffness, "duration_s": duration}

        turn_s = 0.0
        if tcp_rot is not None:
            angle = float(np.linalg.norm(rotation_vector(level @ np.asarray(tcp_rot, dtype=float).T)))
            if angle > TURN_FROM_RAD:
                turn_s = 1.875 * angle / TURN_SPEED_RAD_S  # minimum jerk: peak speed 1.875 x the mean
        across_board = move("carry", above - raised, carry)
        raise_s = max(0.3, 1.875 * float(np.linalg.norm(raised - here)) / CARRY_SPEED_M_S,
                      turn_s - across_board["duration_s"])
        phases = [
            move("carry", raised - here, carry, duration_s=raise_s, begin=_list(here)),
            across_board,
            move("set down", seat - above, carry, duration_s=SET_DOWN_S),
            {"name": "settle", "kind": "hold", "stiffness_n_m": stroke, "press_n": 1.0, "duration_s": SETTLE_S},
            {"name": "stroke", "kind": "stroke", "start": _list(start), "offset_m": _list(travel * along),
             "stiffness_n_m": stroke, "duration_s": spec.duration_s * var.duration_factor,
             "peak_n": spec.peak_force_n * var.peak_force_factor, "handover_shift": var.handover_shift,
             "wobble_amplitude": var.wobble_amplitude, "wobble_phase": var.wobble_phase},
            move("lift", LIFT_HEIGHT_M * up, carry, duration_s=LIFT_S, begin="tcp"),
            {"name": "lift", "kind": "hold", "stiffness_n_m": carry, "duration_s": SETTLE_S},
        ]
        return {"orientation": level.tolist(), "turn_s": turn_s, "up": _list(up), "along": _list(along), "phases": phases}

    def _demonstrate(self, report, deadline: float) -> dict:
        board = (self.planing.begin(self.board, self.board_seed) if self.cut
                 else self.planing.board_state(self.board, self.board_seed))
        pose = np.asarray(self.control.call("hand_state")["tcp_pose"], dtype=float)
        request = self.plan(board, pose[:3, 3], pose[:3, :3])
        reply = self.control.call("hand_programme", **request)
        state = reply["programme"]
        stroke = next(p for p in state["phases"] if p["name"] == "stroke")
        end_s = float(state["end_s"])
        begin_s = float(state["phases"][0]["begin_s"])
        while not state["done"]:
            if time.monotonic() > deadline:
                raise DemonstratorError(f"the demonstration did not finish within {self.timeout_s:.0f} s")
            if self.in_teach is not None and not self.in_teach():
                raise DemonstratorError("the arm left teach mode; the hand let go")
            if self.wait_for_s is not None:
                # past the end by a cycle or two: the hand lets go in the cycle after its last phase
                self.wait_for_s(max(end_s - float(reply["sim_time_s"]), 0.0) + 0.002)
            else:
                time.sleep(DEMONSTRATION_POLL_S)
            reply = self.control.call("hand_state")
            state = reply["programme"]
            fraction = (float(reply["sim_time_s"]) - begin_s) / (end_s - begin_s)
            report(state["phase"] or "done", min(max(fraction, 0.0), 1.0))
        if self.in_teach is not None and not self.in_teach():
            raise DemonstratorError("the arm left teach mode; the hand let go")
        result = self.planing.end() if self.cut else None
        report("done", 1.0)
        travel = np.asarray(request["phases"][4]["offset_m"], dtype=float)
        return {
            "board": self.board, "seed": self.seed, "board_seed": self.board_seed,
            "stroke_start_sim_s": stroke["begin_s"], "stroke_end_sim_s": stroke["end_s"],
            "planned_duration_s": stroke["end_s"] - stroke["begin_s"],
            "planned_travel_m": float(np.linalg.norm(travel)),
            "planned_peak_force_n": request["phases"][4]["peak_n"],
            "peak_contact_force_n": state["peak_contact_force_n"], "start_world_m": request["phases"][4]["start"],
            "along_axis": request["along"], "programme_end_sim_s": end_s, "stroke": result,
        }

    def _release(self) -> None:
        try:
            self.control.call("hand_set", release=True)
        except Exception:  # the emulator may be gone; whatever ended the run is what to report
            pass


def _axis_stiffness(gains, along, across, up) -> np.ndarray:
    """Per world axis stiffness of a diagonal (along, across, up) stiffness, for axis-aligned boards."""
    k = gains[0] * np.abs(along) + gains[1] * np.abs(across) + gains[2] * np.abs(up)
    return k


def _list(values) -> list[float]:
    return [float(v) for v in np.asarray(values, dtype=float).reshape(-1)]


__all__ = ["DemonstratorError", "EmulatedHand", "HandCommandError", "HumanVariation", "ScriptedDemonstrator", "knob_share",
           "minimum_jerk"]
