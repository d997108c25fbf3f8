"""Running planing strokes on the emulated robot over the real FRI path.

:class:`EmulatorStrokeRunner` executes a policy rollout (appliance/trials/
stroke_runner.py) the way the real robot would: the link process streams
SETPOINT_DTYPE points over FRI to the emulated KRC, which plans with the
cutting model on its MuJoCo board (sim/planing_emulation.py); the chips go
on the emulated lab scale, whose reading comes back with the outcome.

One stroke:

1. arm a stroke on the emulator's board (``planing_begin``: preset, seed);
2. approach: hold, move above the rollout's first pose (``approach_height_m``
   over it, minimum-jerk), then down onto the board, pressing lightly
   (``seat_depth_m`` below the board's top face under the first pose,
   2000 N/m). The board's face, not the first pose's height: a demonstration
   cut with a margin before contact starts a little above the board, and a
   stroke begun in the air (normal axis force-controlled) would hit the board
   when its force rises;
3. the rollout as points: its poses, stiffness (4000, 4000, 0, 200, 200, 200)
   so the normal axis is force-controlled, addTcpFT Fz = -normal force
   (pressing the plane on the board), recorded as a "rollout" episode when
   the appliance can record;
4. lift (``lift_height_m``); the emulator ends the stroke when the sole has
   left the board and puts the chips on the scale; read the scale.

The link's force-limit stop (a jam can push back harder than
``stop_force_n``) ends a stroke early: the runner ends the cut (the blade lets
go of the board), resets the link, lifts and reports the stroke with
``details["aborted"]``.

Reproducible: stroke i's random draws (the cutting model's, and the scale's
reading noise of its chips) are seeded from the session seed and i
(``stroke_seed``), not from whatever ran before it. With the appliance holding
the lockstep clock (``Appliance(hold_clock=True)``) every move and stroke
starts at a cycle fixed by the ones before it, so the same command and seed
give the same chips, bit for bit, however loaded the host is.

The board's surface is kept per session as snapshots ``board-after-<n>.npz``
(the board after n strokes). Before stroke i the runner puts the emulator's
board back to snapshot i unless it already is there, so a crash between a
stroke and its row in the store (the board saved, the row not) re-runs the
stroke on the board as it was: the board is never cut more than the store says.
Moves go through appliance/motion.py like every other mover.
"""
from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from appliance import motion
from appliance.errors import UserError
from appliance.events import abort_message
from appliance.motion import CheckedMotion, MotionAborted, MotionError
from appliance.trials.stroke_runner import (MAX_COMMANDED_FORCE_N, StrokeOutcome, StrokeRunner, StrokeRunnerError,
                                            validated_rollout)
from calibration.frames import sign_continuous
from drivers.fri.codec import frame_to_matrix, frames_to_rotations_positions
from drivers.fri.link import TrajectoryState
from drivers.fri.motion import DEFAULT_DAMPING, DEFAULT_HOLD_STIFFNESS
from drivers.fri.trajectory import from_samples
from drivers.types import LinkMode
from sim.control import EmulatorControlError
from sim.planing import preset
from sim.planing_emulation import PlaningControl

STROKE_STIFFNESS = (4000.0, 4000.0, 0.0, 200.0, 200.0, 200.0)  # N/m x3, Nm/rad x3: z (normal) force-controlled
# Free space above the board: peak 0.3 m/s (half the link's limit), so the return to the start
# of a 30 cm stroke takes 1.9 s, not 3.8 s (it was half of every stroke's time).
APPROACH_SPEED_M_S = 0.3
MIN_MOVE_S = 0.4
JAM_SETTLE_S = 0.3  # after a force stop: the cut ended, the robot stays stopped this long before the reset
_SNAPSHOT = re.compile(r"board-after-(\d+)\.npz$")


def stroke_seed(session_seed: int, stroke_index: int) -> int:
    """The seed of stroke ``stroke_index``'s random draws in the emulator (cutting model, scale)."""
    return int(np.random.SeedSequence([int(session_seed), int(stroke_index), 0x57]).generate_state(1)[0])


class EmulatorRunnerError(UserError):
    """The emulated stroke could not be carried out (link refused, emulator missing); names the reason."""


def rotation_from_wxyz(quaternion_wxyz: np.ndarray) -> np.ndarray:
    """(n, 4) scalar-first unit quaternions -> (n, 3, 3) rotation matrices."""
    q = np.asarray(quaternion_wxyz, dtype=float).reshape(-1, 4)
    return Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()


def wxyz_from_frames(frames12: np.ndarray) -> np.ndarray:
    """(n, 12) FRI [R|p] rows -> (n, 4) scalar-first quaternions, sign-continuous."""
    rotations = frames_to_rotations_positions(frames12)[0]
    return sign_continuous(Rotation.from_matrix(rotations).as_quat())[:, [3, 0, 1, 2]]


def rollout_from_samples(samples: np.ndarray) -> dict[str, np.ndarray]:
    """Cycle samples (CYCLE_SAMPLE_DTYPE) -> rollout arrays on the KRC's clock.

    t_s: the KRC's time stamps from the first sample (the emulator's simulated
    time, also right in lockstep); position_m and quaternion_wxyz: the measured
    TCP; normal_force_n: the estimated external force along the task frame's
    z (what the board pushes back with), clipped at 0.
    """
    if len(samples) < 2:
        raise EmulatorRunnerError(f"only {len(samples)} cycle samples recorded: no stroke to report")
    t = samples["krc_time_s"].astype(float)
    frames = samples["msr_cart_pos"].reshape(-1, 12)
    return {
        "t_s": t - t[0],
        "position_m": frames.reshape(-1, 3, 4)[:, :, 3].copy(),
        "quaternion_wxyz": wxyz_from_frames(frames),
        "normal_force_n": np.clip(samples["est_ext_tcp_ft"][:, 2].astype(float), 0.0, None),
    }


def stroke_points(rollout: dict[str, np.ndarray], stiffness=STROKE_STIFFNESS, damping=DEFAULT_DAMPING) -> np.ndarray:
    """SETPOINT_DTYPE points of a validated rollout: its poses, addTcpFT Fz = -normal force."""
    n = rollout["t_s"].size
    tcp_ft = np.zeros((n, 6))
    tcp_ft[:, 2] = -np.clip(rollout["normal_force_n"], 0.0, None)
    return from_samples(rollout["t_s"], rotation_from_wxyz(rollout["quaternion_wxyz"]), rollout["position_m"],
                        tcp_ft, stiffness, damping)


def slowed_to_limit(points: np.ndarray, max_speed_m_s: float, margin: float = 0.99) -> np.ndarray:
    """``points`` with time stretched so their peak speed stays within ``margin``
    of the limit (a demonstration as brisk as the limit allows would otherwise
    be refused for a DMP overshoot of a fraction of a percent). ``max_speed_m_s``:
    the link's (``LinkClient.max_speeds``), which its per-cycle step may set below
    the configured speed (at 1 kHz the default 0.5 mm step allows 0.5 m/s; the
    emulator's demonstrations peak near 0.49 m/s)."""
    pos = points["cart_pos"].reshape(-1, 3, 4)[:, :, 3]
    dt = np.diff(points["t_s"])
    if len(dt) == 0:
        return points
    peak = float((np.linalg.norm(np.diff(pos, axis=0), axis=1) / dt).max())
    allowed = margin * max_speed_m_s
    if peak <= allowed:
        return points
    slowed = points.copy()
    slowed["t_s"] *= peak / allowed
    return slowed


class EmulatorStrokeRunner(StrokeRunner):
    """Strokes on the emulated robot through ``app`` (appliance.service.Appliance with the emulator).

    board / seed: the emulator's board (preset "A".."D", grain seed; the board
    persists in the emulator process, stroke after stroke). state_dir: where
    the board's snapshots are kept (module docstring); None keeps the board in
    the emulator only. record: record each stroke as a "rollout" episode when
    the appliance offers start_recording/stop_recording.
    """

    def __init__(self, app, board: str, seed: int = 0, *, state_dir: str | Path | None = None, record: bool = True,
                 stiffness=STROKE_STIFFNESS, approach_height_m: float = 0.03, seat_depth_m: float = 0.001,
                 lift_height_m: float = 0.05, stroke_timeout_s: float = 60.0, task: str = "planing") -> None:
        self.app = app
        self.board = preset(board).name
        self.seed = int(seed)
        self.state_dir = None if state_dir is None else Path(state_dir)
        self.record = record
        self.stiffness = tuple(float(v) for v in stiffness)
        self.approach_height_m = float(approach_height_m)
        self.seat_depth_m = float(seat_depth_m)
        self.lift_height_m = float(lift_height_m)
        self.stroke_timeout_s = float(stroke_timeout_s)
        self.task = task
        self.planing = PlaningControl(app.emulator_control())
        self.motion = CheckedMotion(app, stiffness=DEFAULT_HOLD_STIFFNESS, speed_m_s=APPROACH_SPEED_M_S,
                                    min_move_s=MIN_MOVE_S)
        self.strokes_done = 0
        self._board_after: int | None = None  # the emulator's board is snapshot n (None: not known)

    def provenance(self) -> dict:
        """What a rerun of this runner's strokes needs besides the session (its report's ``reproduce``)."""
        config = self.app.config
        return {"runner": "emulator", "board_seed": self.seed, "stroke_seeds": "SeedSequence([seed, stroke index, 0x57])",
                "lockstep": bool(getattr(self.app, "lockstep", False)),
                "clock_held": bool(self.app.client.clock_held), "cycle_ms": config.robot.cycle_ms,
                "scene": config.emulator.scene, "sensor_calibration": config.sensor.calibration,
                "stiffness": list(self.stiffness), "approach_height_m": self.approach_height_m,
                "approach_speed_m_s": APPROACH_SPEED_M_S,
                "seat_depth_m": self.seat_depth_m, "lift_height_m": self.lift_height_m}

    # --- the board's snapshots ----------------------------------------------------------

    def snapshot_path(self, strokes: int) -> Path:
        return self.state_dir / f"board-after-{strokes}.npz"

    def _board_options(self, stroke_index: int) -> dict:
        """planing_begin options that put the emulator's board at snapshot ``stroke_index``."""
        if self.state_dir is None or self._board_after == stroke_index:
            return {}
        if stroke_index == 0:
            return {"fresh_board": True}
        path = self.snapshot_path(stroke_index)
        if not path.exists():
            raise EmulatorRunnerError(f"the board as it was before stroke {stroke_index + 1} is missing "
                                      f"({path}): the session cannot go on on the same surface")
        return {"fresh_board": True, "state_path": str(path)}

    def _keep_snapshot(self, strokes: int) -> None:
        self.planing.save_board(str(self.snapshot_path(strokes)))
        self._board_after = strokes
        for old in self.state_dir.glob("board-after-*.npz"):
            match = _SNAPSHOT.search(old.name)
            if match and int(match.group(1)) < strokes - 1:  # the one before stays for a crash after this save
                old.unlink(missing_ok=True)

    # --- the stroke -------------------------------------------------------------------

    def run_stroke(self, policy_rollout: dict[str, np.ndarray], stroke_index: int | None = None) -> StrokeOutcome:
        try:
            return self._run_stroke(policy_rollout, self.strokes_done if stroke_index is None else int(stroke_index))
        except EmulatorControlError as exc:
            raise EmulatorRunnerError(f"lost contact with the emulator ({exc}); the session is stored: "
                                      "run the same command to resume") from None

    def _run_stroke(self, policy_rollout: dict[str, np.ndarray], stroke_index: int) -> StrokeOutcome:
        arrays = validated_rollout(policy_rollout)
        if arrays["normal_force_n"].max() > MAX_COMMANDED_FORCE_N:
            raise StrokeRunnerError(f"policy commands {arrays['normal_force_n'].max():.0f} N normal force, above "
                                    f"the {MAX_COMMANDED_FORCE_N:.0f} N limit of a planing stroke")
        points = slowed_to_limit(stroke_points(arrays, self.stiffness), self.app.client.max_speeds[0])
        started = time.monotonic()
        self._ensure_holding()
        board_state = self.planing.begin(self.board, self.seed, stroke_seed=stroke_seed(self.seed, stroke_index),
                                         **self._board_options(stroke_index))
        self._board_after = None  # cut from here on, until saved
        self._approach(points[0], board_state)

        recording = self.record and hasattr(self.app, "start_recording")
        episode_id = None
        if recording:
            episode_id = self.app.start_recording(f"stroke {stroke_index + 1}", self.task, self.board,
                                                  kind="rollout", metadata={"runner": "emulator", "seed": self.seed})
        try:
            end = motion.stream(self.app.client, points, timeout_s=self.stroke_timeout_s + float(arrays["t_s"][-1]),
                                what=f"stroke {stroke_index + 1}", watch=lambda samples: None)
        finally:
            if recording:
                self.app.stop_recording()
        final = end.status
        aborted = final.trajectory_state != TrajectoryState.DONE
        if aborted:
            # A jammed blade still grips the board: end the cut first (as a person stops pushing
            # and tilts the plane out), or the lift pulls against it and latches the force stop again.
            result = self.planing.end()
            self._settle(JAM_SETTLE_S)  # still stopped: reset now and the stale jam force latches the stop again
            self._recover()
            self._lift()
        else:
            self._lift()
            result = self.planing.end()
        reading = self.planing.scale_read_g()
        if self.state_dir is not None:
            self._keep_snapshot(stroke_index + 1)
        self.strokes_done = stroke_index + 1
        measured = rollout_from_samples(end.samples if end.samples is not None else [])
        details = {"simulated": False, "runner": "emulator", "board": self.board, "seed": self.seed,
                   "stroke_number": self.strokes_done, "stroke_seed": stroke_seed(self.seed, stroke_index),
                   "outcome": result["outcome"],
                   "chips_mass_true_g": result["chips_mass_g"], "engaged_fraction": result["engaged_fraction"],
                   "mean_depth_mm": result["mean_depth_mm"], "stalled": result["stalled"],
                   "aborted": None if not aborted else final.trajectory_state.name.lower(),
                   "link_error": final.error or None, "wall_time_s": time.monotonic() - started}
        return StrokeOutcome(episode_id=episode_id, measured=measured, scale_reading_g=reading, details=details)

    # --- motions ------------------------------------------------------------------------

    def _ensure_holding(self) -> None:
        status = self.app.client.status()
        if status.mode == LinkMode.STOPPED:
            self.app.reset()
        if status.mode != LinkMode.HOLD:
            self.app.set_mode("hold")
        self.app.wait_connected(10.0)

    def _settle(self, seconds: float) -> None:
        """Let ``seconds`` of robot time pass (the emulator's cycles; with the lockstep clock held they are granted)."""
        began = self.app.client.status().cycles
        cycles = int(round(seconds / self.app.client.cycle_s))
        self.app.client.wait_until(lambda st: st.cycles >= began + cycles, seconds + 10.0, "the jammed plane to settle")

    def _recover(self) -> None:
        status = self.app.client.status()
        if status.mode == LinkMode.STOPPED:
            self.app.reset()
        self.app.set_mode("hold")

    def _move(self, goal: np.ndarray, what: str) -> None:
        try:
            self.motion.move_to(goal, what)
        except MotionAborted as exc:
            if exc.link_dropped:  # in the operator's words: what was lost, that the arm holds, what to do
                raise EmulatorRunnerError(abort_message(exc.state, what)) from None
            raise EmulatorRunnerError(str(exc)) from None
        except MotionError as exc:
            raise EmulatorRunnerError(str(exc)) from None

    def _approach(self, first_point, board_state: dict) -> None:
        target = frame_to_matrix(first_point["cart_pos"])
        up = target[:3, 2]  # the task frame's z: from the board into the plane
        above = target.copy()
        above[:3, 3] += self.approach_height_m * up
        here = self.motion.measured_pose()
        if np.linalg.norm(here[:3, 3] - above[:3, 3]) > 0.002:
            rise = max(0.0, float((above[:3, 3] - here[:3, 3]) @ up))
            if rise > 0.001:  # after the lift the plane is already higher: no move of min_move_s for nothing
                high = here.copy()
                high[:3, 3] += rise * up
                self._move(high, "the approach height")
            self._move(above, "above the stroke's start")
        seated = target.copy()
        seated[:3, 3] -= (self._height_above_board_m(target[:3, 3], board_state) + self.seat_depth_m) * up
        self._move(seated, "the stroke's start on the board")

    @staticmethod
    def _height_above_board_m(position_m: np.ndarray, board_state: dict) -> float:
        """Height (m) of ``position_m`` above the board's top face, along the face's normal."""
        top = np.asarray(board_state["near_end_world_m"], dtype=float)
        normal = np.asarray(board_state["up_axis"], dtype=float)
        return float((position_m - top) @ normal)

    def _lift(self) -> None:
        try:
            self.motion.lift(self.lift_height_m, "the lift off the board")
        except MotionError as exc:
            raise EmulatorRunnerError(str(exc)) from None
