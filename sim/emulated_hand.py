"""The virtual demonstrator's hands inside the emulator (sim/demonstrator.py has the whole story).

``EmulatedHand`` runs, every cycle on the emulator's clock, the programme of phases the
``ScriptedDemonstrator`` planned (``hand_programme``) or one fixed impedance (``hand_set``): it pushes the
"knob" and "handle" sites toward the phase's target, holds the plane's orientation with a torque at the
handle and closes the person's slow loop every ``PLANNER_PERIOD_S`` of simulated time.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

#: The arm's stiffness (N/m) along the grain, across it and in height while planing, its damping,
#: and the wrist's rotational stiffness (Nm/rad) and damping (Nm s/rad).
STROKE_STIFFNESS_N_M = (6000.0, 2000.0, 0.0)  # in height only the pressing force acts on the board
DAMPING_N_S_M = 250.0
WRIST_GAINS = (100.0, 3.0)
#: The planner's slow integral of the along-grain lag (1/s): it pushes harder while the plane lags.
LAG_INTEGRAL_PER_S = 3.0
MAX_PUSH_N = 250.0
MAX_LAG_PUSH_N = 150.0  # the most the planner adds for a lagging plane
MAX_INTEGRATION_STEP_S = 0.02  # a late update does not count as a long lag
MAX_TORQUE_NM = 30.0
PLANNER_PERIOD_S = 0.005  # the person's slow loop (the lag integral) runs this often, in simulated time
#: The fastest a person turns the plane (rad/s, the peak of a minimum-jerk turn). A step of the wrist's
#: reference instead (30 Nm on axis 7's small inertia) turned axis 7 faster than an LWR can (3.2 rad/s).
TURN_SPEED_RAD_S = 1.0
PHASE_KINDS = ("move", "hold", "stroke")


class HandCommandError(ValueError):
    """A malformed ``hand_set`` request; the message goes back over the control channel."""


def minimum_jerk(u: float) -> tuple[float, float]:
    """Position and speed factors of a rest-to-rest move at phase u (clipped to [0, 1])."""
    u = min(max(u, 0.0), 1.0)
    return u**3 * (10 - 15 * u + 6 * u * u), 30 * u * u * (1 - u) ** 2


def knob_share(u: float, shift: float = 0.0) -> float:
    """The knob's share of the pressing force at stroke phase u: all at the start, half midway, none at the end."""
    v = min(max(u - shift, 0.0), 1.0)
    return 0.5 * (1.0 + math.cos(math.pi * v))


# ----- inside the emulator: the hand's impedance ------------------------------------------


def rotation_vector(rot: np.ndarray) -> np.ndarray:
    """Rotation vector of a 3x3 rotation matrix."""
    cos_angle = min(max((rot[0, 0] + rot[1, 1] + rot[2, 2] - 1.0) / 2.0, -1.0), 1.0)
    angle = math.acos(cos_angle)
    axis = np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
    if angle < 1e-6:
        return 0.5 * axis
    return axis * (angle / (2.0 * math.sin(angle)))


def _rotation_matrix(rotvec: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector (Rodrigues)."""
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-12:
        return np.eye(3)
    x, y, z = rotvec / angle
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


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
        self._turn_s = 0.0  # a programme's turn to its orientation (s; 0: none), from _rot_from by _turn
        self._turn_begin_s = 0.0
        self._rot_from = np.eye(3)
        self._turn = np.zeros(3)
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
        ``{"orientation": 3x3, "turn_s", "up": [3], "along": [3], "phases": [{"name", "kind": "move" | "hold"
        | "stroke", "duration_s", "start": [3] | "previous" | "tcp", "offset_m": [3] (move, stroke),
        "stiffness_n_m": [3], "press_n" (move, hold), "peak_n", "handover_shift", "wobble_amplitude",
        "wobble_phase" (stroke)}, ...]}``; returns the programme's state (with the phases' times).
        ``turn_s`` (default 0: at once): the hand turns the plane from where it is to ``orientation``
        in this many seconds, along a minimum-jerk path."""
        try:
            rot = _rotation(req.get("orientation", np.eye(3)))
            turn_s = float(req.get("turn_s", 0.0))
            if not (math.isfinite(turn_s) and turn_s >= 0.0):
                raise HandCommandError("hand_programme needs turn_s >= 0")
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
        self._turn_s, self._turn_begin_s = turn_s, float(self.physics.data.time)
        if turn_s > 0.0:
            self._rot_from = self._tcp_rot.reshape(3, 3).copy()
            self._turn = rotation_vector(rot @ self._rot_from.T)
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
            omega = rotation_vector(rot @ self._rot_prev.T) / dt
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
        rot_ref = self._rot_ref
        if self._turn_s > 0.0 and t < self._turn_begin_s + self._turn_s:
            turned, _ = minimum_jerk((t - self._turn_begin_s) / self._turn_s)
            rot_ref = _rotation_matrix(turned * self._turn) @ self._rot_from
        torque = kr * rotation_vector(rot_ref @ rot.T) - dr * omega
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
