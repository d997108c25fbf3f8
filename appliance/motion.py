"""Checked motion: the one way every mover above the link moves the arm.

Sessions, the calibration, the stroke runners and the board registration all
move through this module, so every motion is handled alike:

1. pre-check: the link client checks the whole trajectory against the
   safety limits before anything moves (workspace, speed, acceleration,
   force, stiffness, start offset); a refusal is :class:`MotionRefused`
   naming the limit;
2. execute: stream it; when the link cannot take it at this instant (the
   KRC left CMD for a moment), wait for CMD and try again;
3. watch: poll the link until the trajectory ends, feeding the new cycle
   samples to an optional watcher that may stop it (the robot then holds
   where it is): guarded moves stop at contact, strokes at lost contact;
4. lift: moves away along an axis are ordinary checked moves.

Refusals (all :class:`MotionError`, a UserError with an operator's message):
:class:`MotionRefused` (a limit, before motion), :class:`MotionAborted`
(stopped early: the link's trajectory state says why, e.g. the KRC left CMD
or the force stop latched), :class:`MotionTimeout`, :class:`NoContact` (a
guarded move met nothing within its travel).

Poses are 4x4 homogeneous matrices of the frame the KRC reports
(msr_cart_pos), metres; speeds m/s and rad/s; forces N.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from appliance.errors import UserError
from drivers.fri.client import LinkCommandError
from drivers.fri.codec import frame_to_matrix
from drivers.fri.link import TrajectoryState
from drivers.fri.motion import DEFAULT_DAMPING, DEFAULT_HOLD_STIFFNESS
from drivers.fri.shm_protocol import GateEvent
from drivers.fri.safety import TrajectoryRejected
from drivers.fri.trajectory import from_samples, point_to_point
from drivers.types import LinkMode

CONTROL_PERIOD_S = 0.001
#: Trajectory ends caused by the link, not by the motion: worth planning again from where the arm is.
LINK_ABORTS = (TrajectoryState.ABORTED_FRI, TrajectoryState.ABORTED_LINK_LOSS)
START_ATTEMPTS = 3  # a trajectory the link could not take at this instant is offered again
_POLL_S = 0.004
WATCH_GRANT_S = 0.02  # lockstep clock held: a watcher sees the samples this often (emulator seconds)

# A watcher gets the cycle samples that arrived since its last call and returns None to go
# on, or a short reason to stop the motion (the robot then holds where it is).
Watcher = Callable[[np.ndarray], "str | None"]


class MotionError(UserError):
    """A motion refused or ended early; the message says why, for the operator."""


class MotionRefused(MotionError):
    """A limit refused the motion before anything moved."""


class MotionAborted(MotionError):
    """The motion stopped early; ``state`` is the link's trajectory state, ``error`` its text."""

    def __init__(self, message: str, state: TrajectoryState | None = None, error: str = ""):
        super().__init__(message)
        self.state = state
        self.error = error

    @property
    def link_dropped(self) -> bool:
        return self.state in LINK_ABORTS


class MotionTimeout(MotionError):
    """The motion did not end in time; the robot was put on hold."""


class NoContact(MotionError):
    """A guarded move reached the end of its travel without touching anything."""


@dataclass
class MotionEnd:
    """How a streamed motion ended: the link's final status, the watcher's reason if it stopped
    it, and the cycle samples of the motion (when watched)."""

    status: object  # drivers.fri.client.LinkStatus
    stopped_by: str | None
    samples: np.ndarray | None = None

    @property
    def done(self) -> bool:
        return self.stopped_by is None and self.status.trajectory_state == TrajectoryState.DONE


@dataclass(frozen=True)
class Contact:
    """Where a guarded move touched: the measured pose (4x4) where the arm holds against the
    contact, the force against the motion at the first sample past the threshold (N), and how
    far the move had gone to the contact (m)."""

    pose: np.ndarray
    force_n: float
    travel_m: float


def rotation_angle_deg(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Angle (deg) of the rotation taking R_a to R_b."""
    cos = (np.trace(R_a.T @ R_b) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def stream(client, points: np.ndarray, *, timeout_s: float | None = None, what: str = "the motion",
           watch: Watcher | None = None, connect_timeout_s: float = 10.0, joint: bool = False) -> MotionEnd:
    """Pre-check, execute and watch ``points`` (SETPOINT_DTYPE) on ``client`` (a LinkClient).

    ``joint``: the points' joints (``jnt_pos``) in joint position control (checked against the
    joint limits, drivers/fri/joint_safety.py); otherwise their poses in Cartesian impedance. When
    the link holds in the other controller it is switched first (the KRC passes through MON, the
    arm holding), and a motion stopped early holds in the controller it ran in.

    Returns how it ended (done, aborted by the link, or stopped by ``watch``); raises
    MotionRefused before anything moves, MotionTimeout (robot put on hold) after
    ``timeout_s`` (default: 10 s + 20 times the trajectory's duration). With the lockstep
    clock held (drivers/fri/client.py) the emulator runs until the trajectory ends (in
    grants of WATCH_GRANT_S while ``watch`` looks at the samples, so it stops the motion at
    a cycle fixed by the samples, not by the host's scheduling) and ``timeout_s`` counts
    emulator seconds.
    """
    duration = float(points["t_s"][-1]) if len(points) else 0.0
    limit = timeout_s if timeout_s is not None else 10.0 + 20.0 * duration  # a loaded host runs the emulator slower
    if client.status().joint_space != joint:
        try:
            client.set_mode(LinkMode.HOLD, joint=joint)
        except LinkCommandError as exc:
            raise MotionAborted(f"{what}: the robot cannot switch to "
                                f"{'joint position' if joint else 'Cartesian impedance'} control ({exc})") from None
    for attempt in range(START_ATTEMPTS):
        try:
            client.wait_commanding(connect_timeout_s)
        except LinkCommandError as exc:
            raise MotionAborted(f"{what}: the robot is not commanding ({exc})") from None
        reader = client.samples() if watch is not None else None
        try:
            trajectory_id = client.execute(points, joint=joint)
            break
        except TrajectoryRejected as exc:
            raise MotionRefused(f"motion refused: {exc}") from None
        except LinkCommandError as exc:  # not commandable at this instant: wait for CMD and offer it again
            if attempt == START_ATTEMPTS - 1:
                raise MotionRefused(f"motion refused: {exc}") from None
    chunks: list[np.ndarray] = []
    held = client.clock_held
    deadline = (client.status().krc_clock_s if held else time.monotonic()) + limit
    while True:
        status = client.status()
        ours = status.trajectory_id == trajectory_id
        if reader is not None:
            batch = reader.read()
            if len(batch):
                mine = batch[batch["trajectory_id"] == trajectory_id]
                if len(mine):
                    chunks.append(mine)
                    reason = watch(mine)
                    if reason is not None:
                        client.set_mode(LinkMode.HOLD, joint=joint)
                        return MotionEnd(client.status(), reason, np.concatenate(chunks))
        if ours and (status.trajectory_state != TrajectoryState.RUNNING or status.mode == LinkMode.STOPPED):
            if reader is not None:
                tail = reader.read()
                tail = tail[tail["trajectory_id"] == trajectory_id]
                if len(tail):
                    chunks.append(tail)
            return MotionEnd(status, None, np.concatenate(chunks) if chunks else None)
        if (status.krc_clock_s if held else time.monotonic()) > deadline:
            try:
                client.set_mode(LinkMode.HOLD, joint=joint)
            except LinkCommandError:
                pass
            raise MotionTimeout(f"{what} did not finish within {limit:.0f} s{' of emulator time' if held else ''} "
                                f"(trajectory {status.trajectory_state.name.lower()}); the robot holds")
        if held:
            grant = WATCH_GRANT_S if watch is not None else limit
            try:
                client.run_for_s(grant, GateEvent.TRAJECTORY_END | GateEvent.MODE_CHANGE, what)
            except LinkCommandError as exc:
                raise MotionAborted(f"{what}: {exc}") from None
        else:
            time.sleep(_POLL_S)


def execute(client, points: np.ndarray, timeout_s: float | None = None, what: str = "the motion"):
    """``stream`` that raises MotionAborted unless the trajectory ran to its end; returns the final status."""
    end = stream(client, points, timeout_s=timeout_s, what=what)
    state = end.status.trajectory_state
    if state != TrajectoryState.DONE or end.status.mode == LinkMode.STOPPED:
        why = "the force stop latched" if end.status.mode == LinkMode.STOPPED else state.name.lower()
        raise MotionAborted(f"motion stopped early ({why}); the robot holds", state, end.status.error)
    return end.status


def straight_line(T_start: np.ndarray, direction: np.ndarray, travel_m: float, speed_m_s: float,
                  ramp_s: float = 0.1, stiffness=DEFAULT_HOLD_STIFFNESS, damping=DEFAULT_DAMPING,
                  period_s: float = CONTROL_PERIOD_S) -> np.ndarray:
    """A constant-speed line (trapezoidal speed, ``ramp_s`` up and down) from ``T_start`` along
    the unit ``direction`` for ``travel_m``, orientation kept: SETPOINT_DTYPE points."""
    direction = np.asarray(direction, dtype=float)
    direction = direction / np.linalg.norm(direction)
    cruise_s = max(0.0, travel_m / speed_m_s - ramp_s)
    total = cruise_s + 2.0 * ramp_s
    t = np.arange(0.0, total + 0.5 * period_s, period_s)
    t[-1] = total
    # distance of a trapezoid: ramp up (quadratic), cruise, ramp down
    v = travel_m / (cruise_s + ramp_s)
    s = np.where(t < ramp_s, 0.5 * v * t**2 / ramp_s,
                 np.where(t < ramp_s + cruise_s, 0.5 * v * ramp_s + v * (t - ramp_s),
                          travel_m - 0.5 * v * np.maximum(total - t, 0.0) ** 2 / ramp_s))
    positions = T_start[:3, 3] + s[:, None] * direction
    rotations = np.broadcast_to(T_start[:3, :3], (t.size, 3, 3))
    return from_samples(t, rotations, positions, np.zeros((t.size, 6)), stiffness, damping)


def travel_within_workspace(position_m: np.ndarray, direction: np.ndarray, limits, margin_m: float = 0.002) -> float:
    """How far (m) from ``position_m`` along the unit ``direction`` stays ``margin_m`` inside the workspace box."""
    low = np.asarray(limits.workspace_min_m, dtype=float) + margin_m
    high = np.asarray(limits.workspace_max_m, dtype=float) - margin_m
    room = math.inf
    for p, d, lo, hi in zip(position_m, direction, low, high):
        if d > 1e-12:
            room = min(room, (hi - p) / d)
        elif d < -1e-12:
            room = min(room, (lo - p) / d)
    return max(0.0, room)


class CheckedMotion:
    """Point-to-point moves, lifts and guarded moves of one started appliance.

    ``app``: appliance.service.Appliance (``client``, ``execute``, ``set_mode``,
    ``wait_connected``). Moves are minimum-jerk at ``stiffness``, peak speeds
    ``speed_m_s`` / ``speed_rad_s``. A move the LINK ended (the KRC left CMD,
    measurements stopped) is planned again from the measured pose after
    re-entering hold, up to ``link_retries`` times; with a reach tolerance, a
    move that ends short of its goal (the link holds where the arm is when the
    trajectory's time is up) is repeated from there up to ``reach_corrections``
    times. ``say(message)`` reports retries and corrections.
    """

    def __init__(self, app, *, stiffness=DEFAULT_HOLD_STIFFNESS, damping=DEFAULT_DAMPING, speed_m_s: float = 0.15,
                 speed_rad_s: float = 0.6, min_move_s: float = 0.4, link_retries: int = 2,
                 reach_tolerance_m: float | None = None, reach_tolerance_deg: float | None = None,
                 reach_corrections: int = 0, connect_timeout_s: float = 10.0,
                 say: Callable[[str], None] | None = None) -> None:
        self.app = app
        self.stiffness = tuple(float(v) for v in stiffness)
        self.damping = tuple(float(v) for v in damping)
        self.speed_m_s = float(speed_m_s)
        self.speed_rad_s = float(speed_rad_s)
        self.min_move_s = float(min_move_s)
        self.link_retries = int(link_retries)
        self.reach_tolerance_m = reach_tolerance_m
        self.reach_tolerance_deg = reach_tolerance_deg
        self.reach_corrections = int(reach_corrections)
        self.connect_timeout_s = float(connect_timeout_s)
        self.say = say or (lambda message: None)

    @property
    def client(self):
        return self.app.client

    def measured_pose(self) -> np.ndarray:
        return frame_to_matrix(self.client.status().msr_cart_pos)

    # --- moves ----------------------------------------------------------------------------
    def move_to(self, T_goal: np.ndarray, what: str) -> None:
        """Move to ``T_goal`` (4x4); ``what`` names the goal in messages."""
        for attempt in range(self.link_retries + 1):
            try:
                if not self.client.status().commanding:
                    self.say("the KRC left CMD: re-entering hold")
                    self.app.set_mode("hold")
                    self.app.wait_connected(self.connect_timeout_s)
                self._reach(T_goal, what)
                return
            except UserError as exc:
                status = self.client.status()
                link_failed = status.trajectory_state in LINK_ABORTS or not status.commanding
                if not link_failed or attempt == self.link_retries:
                    raise
                self.say(f"{exc}; trying again")

    def lift(self, height_m: float, what: str = "the lift", axis: np.ndarray | None = None) -> None:
        """Move ``height_m`` along ``axis`` (default: the tool's own z), orientation kept."""
        T = self.measured_pose()
        direction = T[:3, 2] if axis is None else np.asarray(axis, dtype=float)
        T[:3, 3] += height_m * direction / np.linalg.norm(direction)
        self.move_to(T, what)

    def _reach(self, T_goal: np.ndarray, what: str) -> None:
        tolerance_m, tolerance_deg = self.reach_tolerance_m, self.reach_tolerance_deg
        for correction in range(self.reach_corrections + 1):
            self._move_once(T_goal, what)
            if tolerance_m is None and tolerance_deg is None:
                return
            T_now = self.measured_pose()
            error_deg = rotation_angle_deg(T_now[:3, :3], T_goal[:3, :3])
            error_m = float(np.linalg.norm(T_now[:3, 3] - T_goal[:3, 3]))
            if error_deg <= (tolerance_deg or math.inf) and error_m <= (tolerance_m or math.inf):
                return
            if correction < self.reach_corrections:
                self.say(f"{error_deg:.1f} deg / {1000 * error_m:.1f} mm short of {what}: moving again")
        raise MotionAborted(
            f"move to {what}: the arm stopped {error_deg:.1f} deg / {1000 * error_m:.1f} mm from the target after "
            f"{self.reach_corrections} corrections (tolerance {tolerance_deg or math.inf:g} deg / "
            f"{1000 * (tolerance_m or math.inf):g} mm): a joint limit, an obstacle, or a cable holding it?")

    def _move_once(self, T_goal: np.ndarray, what: str) -> None:
        T_now = self.measured_pose()
        angle = math.radians(rotation_angle_deg(T_now[:3, :3], T_goal[:3, :3]))
        distance = float(np.linalg.norm(T_goal[:3, 3] - T_now[:3, 3]))
        # Minimum jerk peaks at 1.875 x the mean speed and at 5.774 d / T^2 acceleration (kept
        # within 80 % of the limit: a short move is as quick as the limits allow, not min_move_s).
        accel = 0.8 * self.client.limits.max_acceleration_m_s2
        # Within what the link's per-cycle steps allow on this cycle (a move planned faster would
        # be refused; the link would otherwise leave the arm behind its setpoint).
        max_m_s, max_rad_s = self.client.max_speeds
        speed_m_s, speed_rad_s = min(self.speed_m_s, 0.95 * max_m_s), min(self.speed_rad_s, 0.95 * max_rad_s)
        duration = max(self.min_move_s, 1.875 * angle / speed_rad_s, 1.875 * distance / speed_m_s,
                       math.sqrt(5.774 * distance / accel))
        points = point_to_point(T_now, T_goal, duration, CONTROL_PERIOD_S, self.stiffness, self.damping)
        try:
            self.app.execute(points)  # the default timeout allows for an emulator slowed by a busy host
        except MotionAborted as exc:
            raise MotionAborted(f"move to {what} failed: {exc}", exc.state, exc.error) from None
        except MotionError as exc:
            raise type(exc)(f"move to {what} failed: {exc}") from None
        except (UserError, ValueError, RuntimeError) as exc:  # an appliance without this module's errors
            raise MotionAborted(f"move to {what} failed: {exc}") from None

    def settle(self, still_m_s: float = 0.003, window_s: float = 0.02, timeout_s: float = 1.0) -> bool:
        """Wait (up to ``timeout_s``) until the arm has come to rest after a move (TCP speed
        below ``still_m_s`` over ``window_s`` of cycles); True when it did. A guarded move that
        starts while the arm still drifts lands sliding. With the lockstep clock held the
        emulator runs ``window_s`` per look and ``timeout_s`` counts emulator seconds."""
        client = self.client
        held = client.clock_held
        clock = (lambda: client.status().krc_clock_s) if held else time.monotonic
        deadline = clock() + timeout_s
        while clock() < deadline:
            if held:
                client.run_for_s(window_s, what="the arm to settle")
            recent = self.app.recent_samples(window_s)
            if len(recent) >= 2:
                p = recent["msr_cart_pos"].reshape(-1, 3, 4)[:, :, 3]
                elapsed = float(recent["krc_time_s"][-1] - recent["krc_time_s"][0])
                if elapsed > 0 and np.linalg.norm(p[-1] - p[0]) / elapsed < still_m_s:
                    return True
            if not held:
                time.sleep(0.005)
        return False

    # --- guarded moves --------------------------------------------------------------------
    def guarded_move(self, direction: np.ndarray, travel_m: float, speed_m_s: float, threshold_n: float,
                     force_against: Callable[[np.ndarray], np.ndarray], what: str) -> Contact:
        """Move slowly along ``direction`` until the force against the motion passes ``threshold_n``.

        ``force_against(samples)`` gives, per cycle sample, the contact force (N) opposing the
        motion (e.g. the F/T force along the board's normal for a move down onto it). The
        move stops at the first sample past the threshold and the robot holds there; a move
        that covers ``travel_m`` without contact raises NoContact, any other end MotionAborted.
        The contact's pose is the measured pose where the arm holds against what it touched
        (it stopped the arm: the measurement does not depend on how late the force reading
        arrived, which a stiff surface makes it worth millimetres at these speeds).
        """
        T_start = self.measured_pose()
        direction = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
        room = travel_within_workspace(T_start[:3, 3], direction, self.client.limits)
        if room < 0.001:
            raise MotionRefused(f"{what}: the arm is at the edge of the workspace limits in that direction")
        travel_m = min(travel_m, room)
        points = straight_line(T_start, direction, travel_m, speed_m_s, stiffness=self.stiffness,
                               damping=self.damping)
        contact: dict = {}

        def watch(samples: np.ndarray) -> str | None:
            force = np.asarray(force_against(samples), dtype=float)
            past = np.flatnonzero(force > threshold_n)
            if past.size == 0:
                return None
            contact["force"] = float(force[int(past[0])])
            return "contact"

        end = stream(self.client, points, what=what, watch=watch, connect_timeout_s=self.connect_timeout_s)
        if end.stopped_by == "contact":
            pose = self.measured_pose()
            travel = float(np.dot(pose[:3, 3] - T_start[:3, 3], direction))
            return Contact(pose, contact["force"], travel)
        if end.status.mode == LinkMode.STOPPED:
            raise MotionAborted(f"{what}: the force stop latched (the measured force passed the stop limit)",
                                end.status.trajectory_state, end.status.error)
        if end.status.trajectory_state == TrajectoryState.DONE:
            raise NoContact(f"{what}: no contact within {1000 * travel_m:.0f} mm (force stayed below "
                            f"{threshold_n:g} N)")
        raise MotionAborted(f"{what} stopped early ({end.status.trajectory_state.name.lower()})",
                            end.status.trajectory_state, end.status.error)
