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

A person is a slow planner with a springy arm: the ``ScriptedDemonstrator``
(the planner, in any process) sends the hand a moving target every update
(``hand_set``: the target's position and velocity at a simulated time, the
arm's stiffness and damping, the pressing force and its knob share), and
``EmulatedHand`` (inside the emulator, every cycle) pushes knob and handle
toward the target extrapolated to the current time, holding the plane's
orientation with a torque at the handle. The planner closes the slow loop on
the truth it gets back: it integrates the along-grain lag into a harder
push, as a person does when the plane bites. Because the arm's feedback runs
at 1 kHz in the emulator and the plan is timed on the simulated clock, the
stroke is the same whatever the update rate or the lockstep speed.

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
PLANNER_PERIOD_S = 0.005  # the planner's update spacing in simulated time (when the channel keeps up)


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


class EmulatedHand:
    """A person's arm on the plane's knob and handle, run by the emulator every cycle while engaged.

    Force on the plane (world frame, N): ``K (p_ref + v_ref (t - t_ref) - p) +
    D (v_ref - v) + force_n - press_n * up`` with ``p`` the tcp, limited to
    ``MAX_PUSH_N``; the knob takes ``knob_fraction`` of the pressing, the
    handle the rest and all of the guiding force, plus the wrist torque
    ``k_r * rotvec(R_ref R^T) - d_r * omega`` (Nm, limited to ``MAX_TORQUE_NM``)
    and the grip's torque that makes the guiding force act as if through the
    tcp (a person pushes the plane along the board, not over its toe).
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
        self._damping = np.zeros(3)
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
        self._segment = None
        self._programme = None

    def set(self, req: dict) -> None:
        """Take a new target (a ``hand_set`` request); ``{"release": true}`` lets go."""
        if req.get("release"):
            self.engaged = False
            self.physics.clear_external_wrench("knob")
            self.physics.clear_external_wrench("handle")
            return
        try:
            self._p_ref = _vec3(req, "position_m")
            self._v_ref = _vec3(req, "velocity_m_s", (0.0, 0.0, 0.0))
            self._stiffness = _vec3(req, "stiffness_n_m")
            self._damping = _vec3(req, "damping_n_s_m", (DAMPING_N_S_M,) * 3)
            self._force = _vec3(req, "force_n", (0.0, 0.0, 0.0))
            self._up = _vec3(req, "up", (0.0, 0.0, 1.0))
            rot = np.asarray(req.get("orientation", np.eye(3)), dtype=float)
            press = float(req.get("press_n", 0.0))
            knob = float(req.get("knob_fraction", 0.5))
            t_ref = float(req.get("ref_time_s", self.physics.data.time))
        except (TypeError, ValueError) as exc:
            raise HandCommandError(f"bad hand_set request: {exc}") from None
        if rot.shape != (3, 3) or not np.all(np.isfinite(rot)):
            raise HandCommandError("hand_set orientation must be a finite 3x3 rotation matrix")
        if not (math.isfinite(press) and press >= 0.0 and 0.0 <= knob <= 1.0 and math.isfinite(t_ref)):
            raise HandCommandError("hand_set needs press_n >= 0, knob_fraction in [0, 1] and a finite ref_time_s")
        self._rot_ref = rot
        self._press = press
        self._knob_fraction = knob
        self._t_ref = t_ref
        self._segment = _segment(req.get("segment"))
        self._programme = _programme(req.get("press_programme"))
        if not self.engaged:
            self._t_prev = None
        self.engaged = True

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
        if self._segment is not None:  # a planned minimum-jerk move: the hand runs it on its own
            t0, duration, start, offset = self._segment
            s, ds = minimum_jerk((t - t0) / duration)
            target = start + s * offset
            v_ref = (ds / duration) * offset
        else:
            target = self._p_ref + self._v_ref * (t - self._t_ref)
            v_ref = self._v_ref
        press_n, knob_fraction = self._press, self._knob_fraction
        if self._programme is not None:
            press_n, knob_fraction = self._programme(t)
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
        press = -press_n * self._up
        knob = knob_fraction * press
        self.physics.apply_external_wrench("knob", knob, self._zero3)
        self.physics.apply_external_wrench("handle", force + press - knob, torque)


def _segment(spec) -> tuple[float, float, np.ndarray, np.ndarray] | None:
    """{"t0_s", "duration_s", "start_m", "offset_m"} -> a minimum-jerk move for the hand, or None."""
    if spec is None:
        return None
    if not isinstance(spec, dict):
        raise HandCommandError("hand_set segment must be an object {t0_s, duration_s, start_m, offset_m}")
    t0, duration = float(spec.get("t0_s", math.nan)), float(spec.get("duration_s", math.nan))
    if not (math.isfinite(t0) and math.isfinite(duration) and duration > 0.0):
        raise HandCommandError("hand_set segment needs a finite t0_s and a positive duration_s")
    return t0, duration, _vec3(spec, "start_m"), _vec3(spec, "offset_m")


def _programme(spec):
    """{"t0_s", "duration_s", "peak_n", "handover_shift", "wobble_amplitude", "wobble_phase"} -> t -> (press, knob share)."""
    if spec is None:
        return None
    if not isinstance(spec, dict):
        raise HandCommandError("hand_set press_programme must be an object")
    try:
        t0, duration, peak = float(spec["t0_s"]), float(spec["duration_s"]), float(spec["peak_n"])
        shift = float(spec.get("handover_shift", 0.0))
        amplitude, phase = float(spec.get("wobble_amplitude", 0.0)), float(spec.get("wobble_phase", 0.0))
    except (KeyError, TypeError, ValueError) as exc:
        raise HandCommandError(f"hand_set press_programme needs t0_s, duration_s, peak_n: {exc}") from None
    if not (duration > 0.0 and 0.0 <= peak <= MAX_PUSH_N and math.isfinite(t0)):
        raise HandCommandError("hand_set press_programme needs duration_s > 0 and 0 <= peak_n <= 400")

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
        raise HandCommandError(f"hand_set needs {name!r} (3 numbers)")
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise HandCommandError(f"hand_set {name!r} must be 3 finite numbers, got {value!r}")
    return arr


# ----- the person: plan and slow loop ------------------------------------------------------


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
    asked before every update, ends the demonstration (DemonstratorError, the
    hand lets go) once the arm left it, so the hand never pushes a holding arm.
    """

    def __init__(self, control, board: str, seed: int = 0, *, board_seed: int = 0, cut: bool = True,
                 timeout_s: float = 120.0, in_teach: Callable[[], bool] | None = None) -> None:
        self.control = control
        self.board = preset(board).name
        self.spec = demo_spec(self.board)
        self.seed = int(seed)
        self.board_seed = int(board_seed)
        self.cut = cut
        self.timeout_s = float(timeout_s)
        self.in_teach = in_teach
        self.variation = HumanVariation.draw(self.seed)
        self.planing = PlaningControl(control)
        self.updates = 0
        self.max_update_sim_s = 0.0
        self._deadline = 0.0
        self._state: dict = {}

    def run(self, progress: Callable[[str, float], None] | None = None) -> dict:
        """Carry, set down, plane one stroke, lift; returns a summary (times on the simulated clock, s).

        ``progress(phase, fraction)`` is called on every update (phases: carry,
        set down, stroke, lift, done).
        """
        report = progress or (lambda phase, fraction: None)
        self._deadline = time.monotonic() + self.timeout_s
        try:
            return self._demonstrate(report)
        finally:
            self._release()

    def _demonstrate(self, report) -> dict:
        board = (self.planing.begin(self.board, self.board_seed) if self.cut
                 else self.planing.board_state(self.board, self.board_seed))
        near_end = np.asarray(board["near_end_world_m"], dtype=float)
        along = np.asarray(board["along_axis"], dtype=float)
        up = np.asarray(board["up_axis"], dtype=float)
        across = np.cross(up, along)
        spec, var = self.spec, self.variation
        start = near_end + spec.start_along_m * along + var.across_offset_m * across
        travel = spec.travel_m * var.travel_factor
        duration = spec.duration_s * var.duration_factor
        peak = spec.peak_force_n * var.peak_force_factor
        level = np.column_stack([np.cross(along, up), along, up])  # tool axes: toe along the grain, z up
        carry = _axis_stiffness(CARRY_STIFFNESS_N_M, along, across, up)
        stroke = _axis_stiffness(STROKE_STIFFNESS_N_M, along, across, up)

        state = self._hand(position=self._tcp(), stiffness=carry, orientation=level, up=up)
        here = np.asarray(state["tcp_pose"])[:3, 3]
        above = start + CARRY_CLEARANCE_M * up
        raised = here + max(0.0, float((above - here) @ up)) * up
        self._move(raised - here, here, carry, level, up, report, "carry")
        self._move(above - raised, raised, carry, level, up, report, "carry")
        # Set down just below the surface so the plane sits on the board pressing lightly.
        seat = start - 0.002 * up
        self._move(seat - above, above, carry, level, up, report, "set down", duration_s=SET_DOWN_S)
        self._hold(seat, stroke, level, up, SETTLE_S, press_n=1.0)

        t0 = self._now() + PLANNER_PERIOD_S
        segment = {"t0_s": t0, "duration_s": duration, "start_m": _list(start), "offset_m": _list(travel * along)}
        programme = {"t0_s": t0, "duration_s": duration, "peak_n": peak, "handover_shift": var.handover_shift,
                     "wobble_amplitude": var.wobble_amplitude, "wobble_phase": var.wobble_phase}
        lag_integral = 0.0
        contact_peak = 0.0
        while True:
            t = self._now()
            u = (t - t0) / duration
            if u >= 1.0:
                break
            s, _ = minimum_jerk(u)
            lag = float((start + travel * s * along - self._tcp()) @ along)
            lag_integral = min(max(lag_integral + lag * min(self._last_dt, MAX_INTEGRATION_STEP_S), 0.0),
                               MAX_LAG_PUSH_N / (STROKE_STIFFNESS_N_M[0] * LAG_INTEGRAL_PER_S))
            push = STROKE_STIFFNESS_N_M[0] * LAG_INTEGRAL_PER_S * lag_integral
            state = self._hand(position=start, stiffness=stroke, force=push * along, orientation=level, up=up,
                               segment=segment, press_programme=programme)
            contact_peak = max(contact_peak, float(state["contact_normal_force_n"]))
            report("stroke", max(u, 0.0))
        # The hand ran the stroke's programme on the simulated clock; the planner may
        # only notice its end an update later (a busy host, a fast lockstep).
        t_end = t0 + duration

        end = self._tcp()
        self._move(LIFT_HEIGHT_M * up, end, carry, level, up, report, "lift", duration_s=LIFT_S)
        self._hold(end + LIFT_HEIGHT_M * up, carry, level, up, SETTLE_S)
        result = self.planing.end() if self.cut else None
        report("done", 1.0)
        return {
            "board": self.board, "seed": self.seed, "board_seed": self.board_seed,
            "stroke_start_sim_s": t0, "stroke_end_sim_s": t_end,
            "planned_duration_s": duration, "planned_travel_m": travel, "planned_peak_force_n": peak,
            "peak_contact_force_n": contact_peak, "start_world_m": start.tolist(), "along_axis": along.tolist(),
            "updates": self.updates, "max_update_sim_s": self.max_update_sim_s, "stroke": result,
        }

    # --- motions ---------------------------------------------------------------------------

    def _move(self, offset, start, stiffness, orientation, up, report, phase, duration_s=None, press_n=0.0) -> None:
        """A minimum-jerk move by ``offset`` the hand runs on its own; the planner watches until it is done."""
        distance = float(np.linalg.norm(offset))
        if duration_s is None:
            duration_s = max(0.3, 1.875 * distance / CARRY_SPEED_M_S)
        t0 = self._now() + PLANNER_PERIOD_S
        segment = {"t0_s": t0, "duration_s": duration_s, "start_m": _list(start), "offset_m": _list(offset)}
        while True:
            u = (self._now() - t0) / duration_s
            self._hand(position=start, stiffness=stiffness, press_n=press_n, orientation=orientation, up=up,
                       segment=segment)
            report(phase, min(max(u, 0.0), 1.0))
            if u >= 1.0:
                return
            self._pace()

    def _hold(self, position, stiffness, orientation, up, duration_s, press_n=0.0) -> None:
        t0 = self._now()
        while self._now() - t0 < duration_s:
            self._hand(position=position, stiffness=stiffness, press_n=press_n, orientation=orientation, up=up)
            self._pace()

    # --- plumbing ----------------------------------------------------------------------------

    def _hand(self, *, position, stiffness, orientation, up, velocity=(0.0, 0.0, 0.0), force=(0.0, 0.0, 0.0),
              press_n: float = 0.0, knob_fraction: float = 0.5, segment: dict | None = None,
              press_programme: dict | None = None) -> dict:
        if time.monotonic() > self._deadline:
            raise DemonstratorError(f"the demonstration did not finish within {self.timeout_s:.0f} s")
        if self.in_teach is not None and not self.in_teach():
            raise DemonstratorError("the arm left teach mode; the hand let go")
        previous = self._state.get("sim_time_s")
        self._state = self.control.call(
            "hand_set", position_m=_list(position), velocity_m_s=_list(velocity), stiffness_n_m=_list(stiffness),
            damping_n_s_m=[DAMPING_N_S_M] * 3, force_n=_list(force), press_n=float(press_n),
            knob_fraction=float(knob_fraction), orientation=np.asarray(orientation, dtype=float).tolist(),
            up=_list(up), ref_time_s=self._state.get("sim_time_s", None) or 0.0, segment=segment,
            press_programme=press_programme)
        self.updates += 1
        now = float(self._state["sim_time_s"])
        self._last_dt = 0.0 if previous is None else max(now - previous, 0.0)
        self.max_update_sim_s = max(self.max_update_sim_s, self._last_dt)
        return self._state

    def _pace(self) -> None:
        """Leave the emulator about one planner period of simulated time between updates."""
        time.sleep(PLANNER_PERIOD_S * 0.5)

    def _now(self) -> float:
        if "sim_time_s" not in self._state:
            self._state = self.control.call("hand_state")
        return float(self._state["sim_time_s"])

    def _tcp(self) -> np.ndarray:
        if "tcp_pose" not in self._state:
            self._state = self.control.call("hand_state")
        return np.asarray(self._state["tcp_pose"], dtype=float)[:3, 3]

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
