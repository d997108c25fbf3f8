"""Running planing strokes on a real robot (a KRC over FRI, or the emulator as a black box).

:class:`LabStrokeRunner` knows the board only from its registration
(appliance/trials/board_registration.py) and the chips only from the lab
balance or the operator. One stroke:

1. check the stroke lies on the registered board (start and end within its
   extent, ``edge_margin_m`` inside); refuse otherwise;
2. approach: up to ``approach_height_m`` above the board (when lower), then
   above the stroke's first pose (its orientation);
3. guarded descent along the board's normal until the contact force passes
   ``contact_threshold_n`` (appliance/motion.py);
4. the stroke policy as points from the contact: its poses (shifted along the
   normal onto the contact), Cartesian impedance stiff along the board and
   compliant along its normal (4000, 4000, 0 N/m), addTcpFT Fz = -normal
   force, recorded as a "rollout" episode; watched every few milliseconds:
   contact is lost when the measured normal force stays below a quarter of
   the commanded one (and under ``lost_contact_n``) for ``lost_contact_s``
   while more than ``min_commanded_n`` is commanded, or the sole drops
   ``drop_m`` below the board's plane (off an edge); the robot then holds;
5. lift ``lift_height_m`` along the normal (the next stroke's approach takes
   the arm back; a lift after a failed descent returns above its start);
6. weigh the chips on the balance when one is attached (appliance/trials/
   weighing.py); a refusal is kept in the outcome and the operator types it.

A stroke that lost contact, tripped the force stop or was aborted by the link
is returned marked ``details["failed"]`` with what happened and what to do.
After a force stop the robot stays stopped until the operator resets it:
``confirm_reset(message)`` asks (the CLI waits for Enter; it returns False to
leave the robot stopped, and the next stroke is refused until a reset).
"""
from __future__ import annotations

import time

import numpy as np

from appliance import motion
from appliance.api import BoardFrame
from appliance.errors import UserError
from appliance.motion import LINK_ABORTS, CheckedMotion, MotionAborted, MotionError
from appliance.trials.board_registration import contact_force_along
from appliance.trials.emulator_runner import (STROKE_STIFFNESS, rollout_from_samples, slowed_to_limit,
                                              stroke_points)
from appliance.trials.stroke_runner import (MAX_COMMANDED_FORCE_N, StrokeOutcome, StrokeRunner, StrokeRunnerError,
                                            validated_rollout)
from appliance.trials.weighing import ChipWeighingError
from drivers.fri.codec import frame_to_matrix
from drivers.fri.link import TrajectoryState
from drivers.types import LinkMode


class LabRunnerError(UserError):
    """A stroke the lab runner cannot start (robot stopped, stroke off the board); says what to do."""


class LabStrokeRunner(StrokeRunner):
    """Strokes on a registered board through ``app`` (appliance.service.Appliance on any robot).

    scale: an appliance.trials.weighing.ChipScale, or None (the operator types the weights);
    say(message): progress for the operator; confirm_reset(message) -> bool: may the robot be
    reset after a force stop (None: never, the operator resets it).
    """

    def __init__(self, app, board: BoardFrame, board_name: str, *, scale=None, record: bool = True,
                 say=lambda message: None, confirm_reset=None, stiffness=STROKE_STIFFNESS, approach_height_m: float = 0.02,
                 descent_speed_m_s: float = 0.03, contact_threshold_n: float = 5.0, lift_height_m: float = 0.03,
                 move_speed_m_s: float = 0.5,
                 edge_margin_m: float = 0.005, lost_contact_n: float = 2.0, lost_contact_s: float = 0.1,
                 min_commanded_n: float = 10.0, drop_m: float = 0.005, stroke_timeout_s: float = 60.0,
                 task: str = "planing") -> None:
        self.app = app
        self.board = board
        self.board_name = board_name
        self.scale = scale
        self.record = record
        self.say = say
        self.confirm_reset = confirm_reset
        self.stiffness = tuple(float(v) for v in stiffness)
        self.approach_height_m = float(approach_height_m)
        self.descent_speed_m_s = float(descent_speed_m_s)
        self.contact_threshold_n = float(contact_threshold_n)
        self.lift_height_m = float(lift_height_m)
        self.edge_margin_m = float(edge_margin_m)
        self.lost_contact_n = float(lost_contact_n)
        self.lost_contact_s = float(lost_contact_s)
        self.min_commanded_n = float(min_commanded_n)
        self.drop_m = float(drop_m)
        self.stroke_timeout_s = float(stroke_timeout_s)
        self.task = task
        self.motion = CheckedMotion(app, speed_m_s=move_speed_m_s, min_move_s=0.25)
        self.strokes_done = 0
        self._sole_down: np.ndarray | None = None  # the plane's orientation at a stroke's start (the demonstration's)

    # --- where things are on the board -------------------------------------------------
    def board_coordinates(self, position_m: np.ndarray) -> np.ndarray:
        """(n, 3) base positions -> (along, across, height above the top face) in metres."""
        relative = np.atleast_2d(position_m) - self.board.origin_m
        return relative @ np.column_stack([self.board.along_axis, self.board.across_axis, self.board.up_axis])

    def check_on_board(self, positions_m: np.ndarray) -> None:
        """StrokeRunnerError unless the stroke's start and end lie on the board."""
        margin, b = self.edge_margin_m, self.board
        for name, point in (("starts", positions_m[0]), ("ends", positions_m[-1])):
            along, across, _ = self.board_coordinates(point)[0]
            off_along = max(margin - along, along - (b.length_m - margin), 0.0)
            off_across = max(abs(across) - (0.5 * b.width_m - margin), 0.0)
            if off_along > 0 or off_across > 0:
                raise StrokeRunnerError(
                    f"the stroke {name} {1000 * max(off_along, off_across):.0f} mm off the registered board "
                    f"(at {1000 * along:.0f} mm along, {1000 * across:+.0f} mm across): register the board again, "
                    "or record the demonstration on the board where it lies")

    # --- the stroke -------------------------------------------------------------------
    def run_stroke(self, policy_rollout: dict[str, np.ndarray], stroke_index: int | None = None) -> StrokeOutcome:
        index = self.strokes_done if stroke_index is None else int(stroke_index)
        arrays = validated_rollout(policy_rollout)
        if arrays["normal_force_n"].max() > MAX_COMMANDED_FORCE_N:
            raise StrokeRunnerError(f"policy commands {arrays['normal_force_n'].max():.0f} N normal force, above "
                                    f"the {MAX_COMMANDED_FORCE_N:.0f} N limit of a planing stroke")
        self.check_on_board(arrays["position_m"])
        points = slowed_to_limit(stroke_points(arrays, self.stiffness), self.app.client.max_speeds[0])
        started = time.monotonic()
        self._ensure_holding()
        up = self.board.up_axis
        first = frame_to_matrix(points["cart_pos"][0])
        self._sole_down = first[:3, :3].copy()
        height = self.board_coordinates(first[:3, 3])[0, 2]
        above = first.copy()
        above[:3, 3] += (self.approach_height_m - height) * up
        self._move_above(above)
        self.motion.settle()  # a sole landing while the arm still drifts along the grain starts a cut at rest
        contact = self._descend(above, index)
        shift = float((contact.pose[:3, 3] - first[:3, 3]) @ up)
        seated = points.copy()
        frames = seated["cart_pos"].reshape(-1, 3, 4)
        frames[:, :, 3] += shift * up
        seated["cart_pos"] = frames.reshape(-1, 12)

        episode_id = None
        recording = self.record and hasattr(self.app, "start_recording")
        if recording:
            episode_id = self.app.start_recording(f"stroke {index + 1}", self.task, self.board_name, kind="rollout",
                                                  metadata={"runner": "lab", "board_frame": self.board.to_dict()})
        watch = _ContactWatch(self, np.clip(arrays["normal_force_n"], 0.0, None), contact.pose[:3, 3] @ up)
        try:
            end = motion.stream(self.app.client, seated, timeout_s=self.stroke_timeout_s + float(arrays["t_s"][-1]),
                                what=f"stroke {index + 1}", watch=watch)
        finally:
            if recording:
                self.app.stop_recording()
        failed = self._failure(end)
        if failed:
            self.say(f"stroke {index + 1} failed: {failed}")
        stopped = end.status.mode == LinkMode.STOPPED
        if stopped and self.confirm_reset is not None and self.confirm_reset(
                "free the plane and check the blade; the robot will be reset and lift the plane"):
            self.app.reset()
            stopped = False
        if not stopped:
            self._lift_and_return(None)
        self.strokes_done = index + 1
        measured = rollout_from_samples(end.samples if end.samples is not None else [])
        details = {"simulated": False, "runner": "lab", "board": self.board_name, "stroke_number": index + 1,
                   "contact_height_m": float(contact.pose[:3, 3] @ up - self.board.origin_m @ up),
                   "failed": failed, "trajectory": end.status.trajectory_state.name.lower(),
                   "ended_at_point": end.status.trajectory_index, "points": len(seated),
                   "link_error": end.status.error or None, "wall_time_s": time.monotonic() - started}
        reading = None
        if self.scale is not None:
            try:
                reading = self.scale.weigh(self.say)
            except ChipWeighingError as exc:
                details["scale_refused"] = str(exc)
                self.say(str(exc))
        return StrokeOutcome(episode_id=episode_id, measured=measured, scale_reading_g=reading, details=details)

    def _failure(self, end) -> str | None:
        """What went wrong in the stroke, and what to do (None when it ran to its end)."""
        status = end.status
        if end.stopped_by is not None:
            return f"{end.stopped_by}; the robot held and lifted the plane: check the board is clamped and the " \
                   "stroke lies on it, then go on"
        if status.mode == LinkMode.STOPPED:
            return ("the force stop tripped (the measured force passed the stop limit: a jam, a knot, or the blade "
                    "set too deep); the robot stopped where it was: free the plane, check the blade, then reset "
                    "the stop to go on")
        if status.trajectory_state != TrajectoryState.DONE:
            return (f"the link ended the stroke ({status.trajectory_state.name.lower()}"
                    + (f": {status.error}" if status.error else "") + "); the robot holds: check the link, then go on")
        return None

    # --- moves ------------------------------------------------------------------------
    def _descend(self, above: np.ndarray, index: int):
        """The guarded descent from ``above`` onto the board; once more after a moment's link loss
        (the arm held and is taken back above the start first), which no contact explains."""
        up = self.board.up_axis
        what = f"the descent onto the board for stroke {index + 1}"
        for attempt in range(2):
            try:
                return self.motion.guarded_move(-up, self.approach_height_m + 0.015, self.descent_speed_m_s,
                                                self.contact_threshold_n,
                                                lambda samples: contact_force_along(self.app, samples, up), what)
            except MotionAborted as exc:
                if exc.state not in LINK_ABORTS or attempt == 1:
                    self._lift_and_return(above)
                    raise LabRunnerError(f"{exc}: is the board still clamped where it was registered? Register "
                                         "it again if it moved") from None
                self.say(f"{exc}: the link to the robot was lost for a moment; the arm held: descending again")
                self._lift_and_return(above)
                self.motion.settle()
            except MotionError as exc:
                self._lift_and_return(above)
                raise LabRunnerError(f"{exc}: is the board still clamped where it was registered? Register it "
                                     "again if it moved") from None

    def park_over_board(self, height_m: float = 0.03) -> None:
        """Over the board's middle, ``height_m`` above its top face, sole down as at a stroke's start
        (a stroke may end with the plane tilted): where a session ends, and where the next
        registration by guarded contact starts."""
        self._ensure_holding()
        over = self.motion.measured_pose()
        if self._sole_down is not None:
            over[:3, :3] = self._sole_down
        middle = self.board.origin_m + 0.5 * self.board.length_m * self.board.along_axis
        over[:3, 3] = middle + height_m * self.board.up_axis
        self._move_above(over)

    def _ensure_holding(self) -> None:
        status = self.app.client.status()
        if status.mode == LinkMode.STOPPED:
            raise LabRunnerError("the robot is stopped (e-stop or force stop latched): make the plane free, then "
                                 "reset the stop (panel: Reset; command line: run the same command again)")
        if status.mode != LinkMode.HOLD:
            self.app.set_mode("hold")
        self.app.wait_connected(10.0)

    def _move_above(self, above: np.ndarray) -> None:
        """Up to the approach height over the board (where the arm is), then over the stroke's start."""
        up = self.board.up_axis
        here = self.motion.measured_pose()
        target_height = float(self.board_coordinates(above[:3, 3])[0, 2])
        rise = target_height - float(self.board_coordinates(here[:3, 3])[0, 2])
        try:
            if np.linalg.norm(here[:3, 3] - above[:3, 3]) > 0.002:
                if rise > 0:
                    high = here.copy()
                    high[:3, 3] += rise * up
                    self.motion.move_to(high, "the approach height")
                self.motion.move_to(above, "above the stroke's start")
        except MotionError as exc:
            raise LabRunnerError(str(exc)) from None

    def _lift_and_return(self, above: np.ndarray | None) -> None:
        """Lift off the board; then, when ``above`` is given, return over the stroke's start."""
        try:
            status = self.app.client.status()
            if status.mode != LinkMode.HOLD:
                self.app.set_mode("hold")
            self.motion.lift(self.lift_height_m, "the lift off the board", axis=self.board.up_axis)
            if above is not None:
                self.motion.move_to(above, "above the stroke's start")
        except MotionError as exc:
            raise LabRunnerError(f"after the stroke: {exc}") from None


class _ContactWatch:
    """Watches a running stroke for lost contact (appliance/motion.py watcher)."""

    def __init__(self, runner: LabStrokeRunner, commanded_n: np.ndarray, surface_height_m: float):
        self.runner = runner
        self.commanded_n = commanded_n
        self.surface_height_m = surface_height_m
        self.low_since_s: float | None = None

    def __call__(self, samples: np.ndarray) -> str | None:
        r = self.runner
        up = r.board.up_axis
        heights = samples["msr_cart_pos"].reshape(-1, 3, 4)[:, :, 3] @ up
        drop = self.surface_height_m - float(heights.min())
        along = r.board_coordinates(samples["msr_cart_pos"].reshape(-1, 3, 4)[-1, :, 3])[0, 0]
        if drop > r.drop_m:
            return (f"contact lost: the sole dropped {1000 * drop:.0f} mm below the board's surface at "
                    f"{1000 * along:.0f} mm along it (off an edge?)")
        index = np.clip(samples["trajectory_index"].astype(int), 0, len(self.commanded_n) - 1)
        commanded = self.commanded_n[index]
        measured = contact_force_along(r.app, samples, up)
        low = (commanded > r.min_commanded_n) & (measured < np.minimum(r.lost_contact_n, 0.25 * commanded))
        times = samples["krc_time_s"]
        for i in np.flatnonzero(np.isfinite(measured)):
            if low[i]:
                if self.low_since_s is None:
                    self.low_since_s = float(times[i])
                if float(times[i]) - self.low_since_s >= r.lost_contact_s:
                    return (f"contact lost: the normal force stayed below {r.lost_contact_n:g} N for "
                            f"{1000 * r.lost_contact_s:.0f} ms at {1000 * along:.0f} mm along the board "
                            f"({commanded[i]:.0f} N commanded)")
            else:
                self.low_since_s = None
        return None


def demonstration_on_board(frame: BoardFrame, board_name: str, tool_rotation: np.ndarray,
                           seed: int = 0) -> dict[str, np.ndarray]:
    """The board's typical stroke (appliance/trials/stroke_runner.py simulated_demonstration: its
    path and force with the human variability of ``seed``) laid onto a registered board, the
    plane held at the orientation the board was registered with: a demonstration for a robot
    that has none recorded yet."""
    from appliance.trials.emulator_runner import wxyz_from_frames
    from appliance.trials.stroke_runner import SIMULATED_BOARD_ORIGIN_M, simulated_demonstration

    demo = simulated_demonstration(board_name, seed=seed)
    relative = demo["position_m"] - np.asarray(SIMULATED_BOARD_ORIGIN_M)  # along x, across y, up z
    axes = np.column_stack([frame.along_axis, frame.across_axis, frame.up_axis])
    positions = frame.origin_m + relative @ axes.T
    frames = np.concatenate([np.broadcast_to(np.asarray(tool_rotation, dtype=float), (len(positions), 3, 3)),
                             positions[:, :, None]], axis=2).reshape(-1, 12)
    return {**demo, "position_m": positions, "quaternion_wxyz": wxyz_from_frames(frames)}
