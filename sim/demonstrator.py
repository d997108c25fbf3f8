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

from sim.planing import demo_spec, preset
from sim.planing_emulation import PlaningControl

#: The arm's stiffness (N/m) along the grain, across it and in height, its damping ratio,
#: and the wrist's rotational stiffness (Nm/rad) and damping (Nm s/rad).
CARRY_STIFFNESS_N_M = (2000.0, 2000.0, 2000.0)
STROKE_STIFFNESS_N_M = (6000.0, 2000.0, 0.0)  # in height only the pressing force acts on the board
DAMPING_N_S_M = 250.0
WRIST_GAINS = (100.0, 3.0)
#: The planner's slow integral of the along-grain lag (1/s): it pushes harder while the plane lags.
LAG_INTEGRAL_PER_S = 3.0
MAX_PUSH_N = 250.0
MAX_LAG_PUSH_N = 150.0  # the most the planner adds for a lagging plane
MAX_INTEGRATION_STEP_S = 0.02  # a late update does not count as a long lag
MAX_TORQUE_NM = 30.0
CARRY_CLEARANCE_M = 0.02
SET_DOWN_S = 0.5
SETTLE_S = 0.2
LIFT_HEIGHT_M = 0.05
LIFT_S = 0.5
CARRY_SPEED_M_S = 0.2
PLANNER_PERIOD_S = 0.005  # the person's slow loop (the lag integral) runs this often, in simulated time
DEMONSTRATION_POLL_S = 0.01  # how often (wall clock) the planner looks at the hand while it waits
PHASE_KINDS = ("move", "hold", "stroke")


class DemonstratorError(RuntimeError):
    """The demonstration could not be carried out (emulator not answering, too slow); names the reason."""


class HandCommandError(ValueError):
    """A malformed ``hand_set`` request; the message goes back over the control channel."""


# ----- inside the emulator: the hand's impedance ------------------------------------------


def _rotation_vector(rot: np.ndarray) -> np.ndarray:
    """Rotation vector of a 3x3 rotation matrix."""
    cos_angle = min(max((rot[0, 0] + rot[1, 1] + rot[2, 2] - 1.0) / 2.0, -1.0), 1.0)
    angle = math.acos(cos_angle)
    axis = np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
    if angle < 1e-6:
        return 0.5 * axis
    return axis * (angle / (2.0 * math.sin(angle)))


@dataclass
class _Phase:
    """One phase of a hand programme (times on the simulated clock, s; world frame, m)."""

    name: str
    kind: str  # "move", "hold" or "stroke"
    begin_s: float
    duration_s: float
    start: object  # (3,) array, "previous" (where the last phase's target ended) or "tcp" (the plane, at begin_s)
    offset_m: np.ndarray
    stiffness_n_m: np.ndarray
    press_n: float
    press: Callable[[float], tuple[float, float]] | None = None  # stroke: t -> (pressing force, knob share)

    @property
    def end_s(self) -> float:
        return self.begin_s + self.duration_s


class EmulatedHand:
    """A person's arm on the plane's knob and handle, run by the emulator every cycle while engaged.

    Force on the plane (world frame, N): ``K (p_ref + v_ref (t - t_ref) - p) +
    D (v_ref - v) + force_n - press_n * up`` with ``p`` the tcp, limited to
    ``MAX_PUSH_N``; the knob takes ``knob_fraction`` of the pressing, the
    handle the rest and all of the guiding force, plus the wrist torque
    ``k_r * rotvec(R_ref R^T) - d_r * omega`` (Nm, limited to ``MAX_TORQUE_NM``)
    and the grip's torque that makes the guiding force act as if through the
    tcp (a person pushes the plane along the board, not over its toe).

    Targets come either one at a time (``set``: a ``hand_set`` request) or as
    a whole programme (``run_programme``: a ``hand_programme`` request), which
    the hand runs phase after phase on the simulated clock and lets go at its
    end; ``programme_state`` tells how far it got.
    """

    def __init__(self, physics) -> None:
        self.physics = physics
        self.engaged = False
        model = physics.model
        self._tcp = physics.data.site_xpos[model.site("tcp").id]
        self._tcp_rot = physics.data.site_xmat[model.site("tcp").id]
        self._handle = physics.data.site_xpos[model.site("handle").id]
        self._lever = np.zeros(3)
        self._t_ref = 0.0
        self._p_ref = np.zeros(3)
        self._v_ref = np.zeros(3)
        self._stiffness = np.zeros(3)
        self._damping = np.full(3, DAMPING_N_S_M)
        self._force = np.zeros(3)
        self._up = np.array([0.0, 0.0, 1.0])
        self._press = 0.0
        self._knob_fraction = 0.5
        self._rot_ref = np.eye(3)
        self._wrist = WRIST_GAINS
        self._p_prev = np.zeros(3)
        self._rot_prev = np.eye(3)
        self._t_prev = None
        self._zero3 = np.zeros(3)
        self._phases: list[_Phase] = []
        self._phase_index = 0
        self._phase_start = np.zeros(3)
        self._phase_end = np.zeros(3)
        self._along = np.zeros(3)
        self._lag_integral = 0.0
        self._next_lag_update_s = 0.0
        self._last_lag_update_s = 0.0
        self.programme_done = False
        self.peak_contact_force_n = 0.0

    def set(self, req: dict) -> None:
        """Take a new target (a ``hand_set`` request); ``{"release": true}`` lets go.
        A programme still running is abandoned."""
        if req.get("release"):
            self.release()
            return
        try:
            self._p_ref = _vec3(req, "position_m")
            self._v_ref = _vec3(req, "velocity_m_s", (0.0, 0.0, 0.0))
            self._stiffness = _vec3(req, "stiffness_n_m")
            self._damping = _vec3(req, "damping_n_s_m", (DAMPING_N_S_M,) * 3)
            self._force = _vec3(req, "force_n", (0.0, 0.0, 0.0))
            self._up = _unit(_vec3(req, "up", (0.0, 0.0, 1.0)), "up")
            rot = _rotation(req.get("orientation", np.eye(3)))
            press = float(req.get("press_n", 0.0))
            knob = float(req.get("knob_fraction", 0.5))
            t_ref = float(req.get("ref_time_s", self.physics.data.time))
        except (TypeError, ValueError) as exc:
            raise HandCommandError(f"bad hand_set request: {exc}") from None
        if not (math.isfinite(press) and press >= 0.0 and 0.0 <= knob <= 1.0 and math.isfinite(t_ref)):
            raise HandCommandError("hand_set needs press_n >= 0, knob_fraction in [0, 1] and a finite ref_time_s")
        self._rot_ref = rot
        self._press = press
        self._knob_fraction = knob
        self._t_ref = t_ref
        self._phases = []
        self._engage()

    def run_programme(self, req: dict) -> dict:
        """Take a whole programme (a ``hand_programme`` request) beginning at this cycle:
        ``{"orientation": 3x3, "up": [3], "along": [3], "phases": [{"name", "kind": "move" | "hold"
        | "stroke", "duration_s", "start": [3] | "previous" | "tcp", "offset_m": [3] (move, stroke),
        "stiffness_n_m": [3], "press_n" (move, hold), "peak_n", "handover_shift", "wobble_amplitude",
        "wobble_phase" (stroke)}, ...]}``; returns the programme's state (with the phases' times)."""
        try:
            rot = _rotation(req.get("orientation", np.eye(3)))
            up = _unit(_vec3(req, "up", (0.0, 0.0, 1.0)), "up")
            along = _unit(_vec3(req, "along", (1.0, 0.0, 0.0)), "along")
            specs = req.get("phases")
            if not isinstance(specs, list) or not specs:
                raise HandCommandError("hand_programme needs a non-empty list of phases")
            t = float(self.physics.data.time)
            phases = []
            for number, spec in enumerate(specs):
                phase = _phase(spec, t, number)
                phases.append(phase)
                t = phase.end_s
        except (TypeError, ValueError, KeyError) as exc:
            if isinstance(exc, HandCommandError):
                raise
            raise HandCommandError(f"bad hand_programme request: {exc}") from None
        if isinstance(phases[0].start, str) and phases[0].start == "previous":
            phases[0].start = "tcp"
        self._rot_ref, self._up, self._along = rot, up, along
        self._phases = phases
        self._phase_index = -1
        self._phase_end[:] = self._tcp
        self._damping = np.full(3, DAMPING_N_S_M)
        self._force = np.zeros(3)
        self._v_ref = np.zeros(3)
        self.programme_done = False
        self.peak_contact_force_n = 0.0
        self._engage()
        self._enter_phase(0)
        return self.programme_state()

    def programme_state(self) -> dict:
        """How far the programme got: the current phase, whether it is done, and its times."""
        phases = self._phases
        current = phases[self._phase_index].name if phases and not self.programme_done else None
        return {"phase": current, "done": self.programme_done, "engaged": self.engaged,
                "end_s": phases[-1].end_s if phases else None,
                "phases": [{"name": p.name, "begin_s": p.begin_s, "end_s": p.end_s} for p in phases],
                "peak_contact_force_n": self.peak_contact_force_n}

    def release(self) -> None:
        self.engaged = False
        self.physics.clear_external_wrench("knob")
        self.physics.clear_external_wrench("handle")

    def _engage(self) -> None:
        if not self.engaged:
            self._t_prev = None
        self.engaged = True

    # --- the programme ------------------------------------------------------------------

    def _enter_phase(self, index: int) -> None:
        self._phase_index = index
        phase = self._phases[index]
        if isinstance(phase.start, str):
            start = self._tcp.copy() if phase.start == "tcp" else self._phase_end.copy()
        else:
            start = phase.start
        self._phase_start = start
        self._phase_end = start + phase.offset_m if phase.kind != "hold" else start.copy()
        self._stiffness = phase.stiffness_n_m
        self._press, self._knob_fraction = phase.press_n, 0.5
        self._force = np.zeros(3)
        self._lag_integral = 0.0
        self._next_lag_update_s = phase.begin_s
        self._last_lag_update_s = phase.begin_s

    def _programme_target(self, t: float) -> tuple[np.ndarray, np.ndarray] | None:
        """(target, target velocity) of the phase running at ``t``; None once the programme ended."""
        phases = self._phases
        while t >= phases[self._phase_index].end_s:
            if self._phase_index + 1 == len(phases):
                self.programme_done = True
                self.release()
                return None
            self._enter_phase(self._phase_index + 1)
        phase = phases[self._phase_index]
        if phase.kind == "hold":
            return self._phase_start, self._zero3
        s, ds = minimum_jerk((t - phase.begin_s) / phase.duration_s)
        target = self._phase_start + s * phase.offset_m
        velocity = (ds / phase.duration_s) * phase.offset_m
        if phase.kind == "stroke":
            self._press, self._knob_fraction = phase.press(t)
            if t >= self._next_lag_update_s:
                self._update_lag_push(t, target)
        return target, velocity

    def _update_lag_push(self, t: float, target: np.ndarray) -> None:
        """The person's slow loop: integrate how far the plane lags the plan along the grain."""
        along = self._along
        lag = float((target - self._tcp) @ along)
        dt = min(t - self._last_lag_update_s, MAX_INTEGRATION_STEP_S)
        gain = STROKE_STIFFNESS_N_M[0] * LAG_INTEGRAL_PER_S
        self._lag_integral = min(max(self._lag_integral + lag * dt, 0.0), MAX_LAG_PUSH_N / gain)
        self._force = (gain * self._lag_integral) * along
        self._last_lag_update_s = t
        self._next_lag_update_s = t + PLANNER_PERIOD_S - 0.5 * self.physics.dt_s
        contact = float(self.physics.contact_normal_force_n())
        if contact > self.peak_contact_force_n:
            self.peak_contact_force_n = contact

    # --- every cycle ----------------------------------------------------------------------

    def before_cycle(self) -> None:
        """Push knob and handle for this cycle's physics steps."""
        t = self.physics.data.time
        p = self._tcp
        rot = self._tcp_rot.reshape(3, 3)
        if self._t_prev is None or t <= self._t_prev:
            v = self._zero3
            omega = self._zero3
        else:
            dt = t - self._t_prev
            v = (p - self._p_prev) / dt
            omega = _rotation_vector(rot @ self._rot_prev.T) / dt
        self._t_prev = t
        self._p_prev[:] = p
        self._rot_prev[:] = rot
        if self._phases:
            planned = self._programme_target(t)
            if planned is None:
                return
            target, v_ref = planned
        else:
            target = self._p_ref + self._v_ref * (t - self._t_ref)
            v_ref = self._v_ref
        force = self._stiffness * (target - p) + self._damping * (v_ref - v) + self._force
        norm = float(np.sqrt(force @ force))
        if norm > MAX_PUSH_N:
            force *= MAX_PUSH_N / norm
        kr, dr = self._wrist
        torque = kr * _rotation_vector(self._rot_ref @ rot.T) - dr * omega
        tnorm = float(np.sqrt(torque @ torque))
        if tnorm > MAX_TORQUE_NM:
            torque *= MAX_TORQUE_NM / tnorm
        # The grip turns the guiding push into one through the sole: the handle's
        # lever over the sole would otherwise tip the plane onto its toe.
        np.subtract(self._handle, p, out=self._lever)
        torque -= np.cross(self._lever, force)
        press = -self._press * self._up
        knob = self._knob_fraction * press
        self.physics.apply_external_wrench("knob", knob, self._zero3)
        self.physics.apply_external_wrench("handle", force + press - knob, torque)


def _phase(spec, begin_s: float, number: int) -> _Phase:
    if not isinstance(spec, dict):
        raise HandCommandError(f"hand_programme phase {number + 1} must be an object")
    kind = spec.get("kind")
    if kind not in PHASE_KINDS:
        raise HandCommandError(f"hand_programme phase {number + 1}: kind must be one of {', '.join(PHASE_KINDS)}")
    duration = float(spec.get("duration_s", math.nan))
    if not (math.isfinite(duration) and duration > 0.0):
        raise HandCommandError(f"hand_programme phase {number + 1} needs a positive duration_s")
    start = spec.get("start", "previous")
    if not (isinstance(start, str) and start in ("previous", "tcp")):
        start = _vec3(spec, "start")
    offset = np.zeros(3) if kind == "hold" else _vec3(spec, "offset_m")
    press_n = float(spec.get("press_n", 0.0))
    if not (math.isfinite(press_n) and 0.0 <= press_n <= MAX_PUSH_N):
        raise HandCommandError(f"hand_programme phase {number + 1} needs 0 <= press_n <= {MAX_PUSH_N:g}")
    press = _press_programme(spec, begin_s, duration) if kind == "stroke" else None
    return _Phase(str(spec.get("name", kind)), kind, begin_s, duration, start, offset,
                  _vec3(spec, "stiffness_n_m"), press_n, press)


def _press_programme(spec: dict, t0: float, duration: float):
    """The stroke's pressing: t -> (total pressing force N, knob share), a sin^2 bump with a wobble."""
    try:
        peak = float(spec["peak_n"])
        shift = float(spec.get("handover_shift", 0.0))
        amplitude, phase = float(spec.get("wobble_amplitude", 0.0)), float(spec.get("wobble_phase", 0.0))
    except (KeyError, TypeError, ValueError) as exc:
        raise HandCommandError(f"hand_programme stroke needs peak_n: {exc}") from None
    if not (0.0 <= peak <= MAX_PUSH_N and math.isfinite(shift + amplitude + phase)):
        raise HandCommandError(f"hand_programme stroke needs 0 <= peak_n <= {MAX_PUSH_N:g}")

    def press(t: float) -> tuple[float, float]:
        u = (t - t0) / duration
        if not 0.0 < u < 1.0:
            return 0.0, 0.5
        envelope = math.sin(math.pi * u) ** 2
        wobble = 1.0 + amplitude * envelope * math.sin(4.0 * math.pi * u + phase)
        return peak * envelope * wobble, knob_share(u, shift)

    return press


def _vec3(req: dict, name: str, default=None) -> np.ndarray:
    value = req.get(name, default)
    if value is None:
        raise HandCommandError(f"hand request needs {name!r} (3 numbers)")
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise HandCommandError(f"hand request {name!r} must be 3 finite numbers, got {value!r}")
    return arr


def _unit(vector: np.ndarray, name: str) -> np.ndarray:
    norm = float(np.linalg.norm(vector))
    if norm < 1e-9:
        raise HandCommandError(f"hand request {name!r} must not be zero")
    return vector / norm


def _rotation(value) -> np.ndarray:
    rot = np.asarray(value, dtype=float)
    if rot.shape != (3, 3) or not np.all(np.isfinite(rot)):
        raise HandCommandError("hand request orientation must be a finite 3x3 rotation matrix")
    return rot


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


def minimum_jerk(u: float) -> tuple[float, float]:
    """Position and speed factors of a rest-to-rest move at phase u (clipped to [0, 1])."""
    u = min(max(u, 0.0), 1.0)
    return u**3 * (10 - 15 * u + 6 * u * u), 30 * u * u * (1 - u) ** 2


def knob_share(u: float, shift: float = 0.0) -> float:
    """The knob's share of the pressing force at stroke phase u: all at the start, half midway, none at the end."""
    v = min(max(u - shift, 0.0), 1.0)
    return 0.5 * (1.0 + math.cos(math.pi * v))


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

    def plan(self, board_state: dict, tcp_m: np.ndarray) -> dict:
        """The ``hand_programme`` request of the demonstration from the plane at ``tcp_m`` (m, world)
        on the board of ``board_state`` (sim.planing_emulation board state)."""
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

        phases = [
            move("carry", raised - here, carry, begin=_list(here)),
            move("carry", above - raised, carry),
            move("set down", seat - above, carry, duration_s=SET_DOWN_S),
            {"name": "settle", "kind": "hold", "stiffness_n_m": stroke, "press_n": 1.0, "duration_s": SETTLE_S},
            {"name": "stroke", "kind": "stroke", "start": _list(start), "offset_m": _list(travel * along),
             "stiffness_n_m": stroke, "duration_s": spec.duration_s * var.duration_factor,
             "peak_n": spec.peak_force_n * var.peak_force_factor, "handover_shift": var.handover_shift,
             "wobble_amplitude": var.wobble_amplitude, "wobble_phase": var.wobble_phase},
            move("lift", LIFT_HEIGHT_M * up, carry, duration_s=LIFT_S, begin="tcp"),
            {"name": "lift", "kind": "hold", "stiffness_n_m": carry, "duration_s": SETTLE_S},
        ]
        return {"orientation": level.tolist(), "up": _list(up), "along": _list(along), "phases": phases}

    def _demonstrate(self, report, deadline: float) -> dict:
        board = (self.planing.begin(self.board, self.board_seed) if self.cut
                 else self.planing.board_state(self.board, self.board_seed))
        here = np.asarray(self.control.call("hand_state")["tcp_pose"], dtype=float)[:3, 3]
        request = self.plan(board, here)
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
