"""The guided wrist calibration procedure: tool load (mass, centre of mass, F/T biases).

The procedure on a running appliance: moves, waits, measures, fits, saves. The math it
uses is in ``calibration/`` (poses: planning the orientations; static_window: is a
window still and at which orientation; tool_load: the fit); the ``appliance calibrate``
command (appliance/commands/calibrate.py) runs it from the command line.

``run_calibration(app, frames, data_dir, settings)`` starts from the pose the
arm holds, optionally lifts it clear of the table, then visits a set of
sensor orientations (a cone of ``tilt_deg`` around the start orientation, or
the +-axis set where the tilt allows it). Every move is a minimum-jerk
``point_to_point`` trajectory at the hold stiffness, checked against the
safety limits and executed like any motion. At each orientation it waits
until the arm is still, averages a few hundred F/T samples from the link's
cycle ring together with the measured pose, and finally fits the 10-parameter
static model (:func:`calibration.tool_load.fit_tool_load`). A fit whose
residuals or conditioning fail the quality limits is refused with the
reasons; an accepted one is saved as a dated file under
``<data_dir>/calibration/``. The arm always goes back to the start pose.
With a recorder on the appliance the whole procedure is recorded as an
episode of kind "calibration" (every stream, like a demonstration), and the
calibration file names that recording.

Frames: ``msr_cart_pos`` is the pose of the frame the KRC reports (the TCP
in the emulator). ``frames.T_flange_sensor`` must hold the fixed pose of the
sensor in THAT frame, so ``R_base_sensor = R_base_msr @ R_msr_sensor``.
Units: metres, radians (degrees where a name says so), newtons, N*m, seconds.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from appliance.errors import UserError
from appliance.motion import CheckedMotion, rotation_angle_deg
from calibration.errors import CalibrationError
from calibration.frames import WristFrames, invert_transform
from calibration.poses import PATTERNS, CalibrationOrientation, plan_orientations
from calibration.static_window import StaticWindow, measure_window
from calibration.store import CalibrationRecord, latest_calibration, save_calibration
from calibration.tare import WindowAverage, average_window
from calibration.tool_load import QualityLimits, ToolLoad, fit_quality_problems, fit_tool_load
from drivers.fri.motion import DEFAULT_DAMPING, DEFAULT_HOLD_STIFFNESS

CALIBRATION_SUBDIR = "calibration"


class CalibrationRefused(UserError):
    """The procedure measured, but the fit is not good enough to save.

    ``tool_load`` is the rejected fit (None when the fit itself failed),
    ``poses`` what was measured; the message names every reason.
    """

    def __init__(self, message: str, tool_load: ToolLoad | None, poses: list["PoseMeasurement"]):
        super().__init__(message)
        self.tool_load = tool_load
        self.poses = poses


@dataclass(frozen=True)
class CalibrationSettings:
    """How the procedure moves and measures.

    ``poses``: orientations on the cone (pattern "cone"), besides the start;
    ``tilt_deg``: cone tilt, or for "axes" the largest tilt allowed;
    ``samples``: F/T samples averaged per orientation;
    ``lift_m``: first move up (base +z) by this much, clear of the table;
    ``speed_rad_s`` / ``speed_m_s``: peak speeds of the moves;
    ``settle_s``: wait after each move before averaging;
    ``max_motion_deg`` / ``max_motion_m``: how much the measured pose may
    wander within an averaging window for it to count as static;
    ``timeout_s``: per orientation, to collect a static window;
    ``link_retries``: how often a move the link aborted is retried;
    ``reach_tolerance_deg`` / ``reach_tolerance_m``: how close to the
    target a move must end, else it is repeated from where the arm stopped,
    up to ``reach_corrections`` times.
    """

    poses: int = 6
    tilt_deg: float = 40.0
    samples: int = 300
    pattern: str = "cone"
    lift_m: float = 0.15
    speed_rad_s: float = 0.6
    speed_m_s: float = 0.15
    settle_s: float = 0.6
    max_motion_deg: float = 0.2
    max_motion_m: float = 0.001
    timeout_s: float = 15.0
    link_retries: int = 2
    reach_tolerance_deg: float = 1.0
    reach_tolerance_m: float = 0.003
    reach_corrections: int = 3
    stiffness: tuple[float, ...] = DEFAULT_HOLD_STIFFNESS
    damping: tuple[float, ...] = DEFAULT_DAMPING
    limits: QualityLimits = field(default_factory=QualityLimits)

    def problems(self) -> list[str]:
        """What is wrong with these settings (empty when usable)."""
        found = []
        if self.pattern not in PATTERNS:
            found.append(f"pattern must be one of {', '.join(PATTERNS)}, got {self.pattern!r}")
        if self.pattern == "cone" and self.poses < 3:
            found.append(f"poses must be at least 3 (orientations around the cone), got {self.poses}")
        if not 0.0 < self.tilt_deg <= (90.0 if self.pattern == "cone" else 180.0):
            found.append(f"tilt must be in (0, 90] deg for the cone, (0, 180] for axes, got {self.tilt_deg:g}")
        if self.samples < 10:
            found.append(f"samples must be at least 10 per orientation, got {self.samples}")
        if self.link_retries < 0 or self.reach_corrections < 0:
            found.append(f"link_retries and reach_corrections must be >= 0, got {self.link_retries}, "
                         f"{self.reach_corrections}")
        if not 0.0 <= self.lift_m <= 0.5:
            found.append(f"lift must be 0..0.5 m, got {self.lift_m:g}")
        for name in ("speed_rad_s", "speed_m_s", "settle_s", "max_motion_deg", "max_motion_m", "timeout_s",
                     "reach_tolerance_deg", "reach_tolerance_m"):
            value = getattr(self, name)
            if not (value > 0.0 and math.isfinite(value)):
                found.append(f"{name} must be a positive number, got {value!r}")
        return found


@dataclass(frozen=True)
class PoseMeasurement:
    """One static orientation: the averaged wrench (sensor frame, N, N*m)
    and the mean measured base->sensor rotation of the same window.

    ``target_error_deg``: angle between the measured and the planned sensor
    orientation; ``motion_deg`` / ``motion_m``: how far the measured pose
    wandered within the window.
    """

    label: str
    R_base_sensor: np.ndarray
    wrench: WindowAverage
    target_error_deg: float
    motion_deg: float
    motion_m: float


@dataclass(frozen=True)
class CalibrationResult:
    tool_load: ToolLoad
    record: CalibrationRecord
    poses: list[PoseMeasurement]

    def summary(self) -> dict:
        """The result as plain numbers for a display (units in the keys)."""
        load = self.tool_load
        return {
            "mass_kg": load.mass_kg,
            "com_sensor_mm": (1000.0 * load.com_sensor_m).tolist(),
            "force_bias_n": load.force_bias_n.tolist(),
            "torque_bias_nm": load.torque_bias_nm.tolist(),
            "force_residual_rms_n": load.force_residual_rms_n,
            "torque_residual_rms_nm": load.torque_residual_rms_nm,
            "condition_number": load.condition_number,
            "pose_count": load.pose_count,
            "sensor_serial": self.record.sensor_serial,
            "file": str(self.record.path),
            "recording": self.record.recording,
        }


@dataclass(frozen=True)
class Progress:
    """A step of the procedure, for a progress display.

    ``stage``: "plan", "move", "measure", "fit", "return", "saved";
    ``pose_index`` counts from 0 over ``pose_count`` measured orientations.
    """

    stage: str
    pose_index: int
    pose_count: int
    label: str
    message: str

    @property
    def fraction(self) -> float:
        """Rough share of the procedure done, 0..1 (for a progress bar)."""
        if self.stage == "saved":
            return 1.0
        if self.pose_count <= 0:
            return 0.0
        done = self.pose_index + (0.5 if self.stage == "measure" else 0.0)
        return min(1.0, done / (self.pose_count + 1))


ProgressCallback = Callable[[Progress], None]


def calibration_dir(data_dir: str | Path) -> Path:
    """Where calibration files go: ``<data_dir>/calibration``."""
    return Path(data_dir) / CALIBRATION_SUBDIR


def emulator_wrist_frames(scene: str = "planing") -> WristFrames:
    """The emulator model's fixed frames: sensor in the TCP frame (which the
    emulated KRC reports in msr_cart_pos), tool frame = TCP."""
    from sim.arm_physics import ArmPhysics

    physics = ArmPhysics(scene)
    q = physics.home_q_rad()
    T_base_tcp = physics.forward_kinematics(q, "tcp")
    T_base_sensor = physics.forward_kinematics(q, "ft_site")
    T_tcp_sensor = np.linalg.solve(T_base_tcp, T_base_sensor)
    return WristFrames(T_flange_sensor=T_tcp_sensor, T_sensor_tool=invert_transform(T_tcp_sensor))


def robot_wrist_frames(config, data_dir: str | Path) -> WristFrames:
    """The sensor's fixed pose in the frame a real robot reports, for ``config``
    (appliance.config.Config): from the newest calibration file in
    ``<data_dir>/calibration``, else from the ``[sensor] pose_in_robot_frame``
    setting. (The emulator takes it from its model: appliance/emulation.py.)"""
    try:
        return latest_calibration(calibration_dir(data_dir)).frames
    except CalibrationError as exc:
        if not config.sensor.pose_in_robot_frame:
            raise UserError(
                "the sensor's pose on the robot's reported frame is not known: set [sensor] pose_in_robot_frame "
                f"(x, y, z m, rotation vector rad) or calibrate once with it ({exc})"
            ) from None
        pose = np.asarray(config.sensor.pose_in_robot_frame, dtype=float)
        T = np.eye(4)
        T[:3, :3] = Rotation.from_rotvec(pose[3:]).as_matrix()
        T[:3, 3] = pose[:3]
        return WristFrames(T_flange_sensor=T, T_sensor_tool=invert_transform(T))


def static_window(
    client,
    R_msr_sensor: np.ndarray,
    count: int,
    timeout_s: float,
    max_motion_deg: float,
    max_motion_m: float,
    label: str = "",
    on_moving: Callable[[str], None] | None = None,
) -> StaticWindow:
    """Read windows of ``count`` F/T-carrying cycle samples from ``client``'s
    ring until one is still (measured pose within the motion limits).

    Raises :class:`UserError` naming ``label`` when the sensor saturates or
    no still window arrives within ``timeout_s``.
    """
    deadline = time.monotonic() + timeout_s
    last_motion = (float("nan"), float("nan"))
    while time.monotonic() < deadline:
        samples = _collect(client, count, deadline, label)
        if samples is None:
            break
        window = measure_window(samples, R_msr_sensor)
        if window.is_still(max_motion_deg, max_motion_m):
            return window
        last_motion = (window.motion_deg, window.motion_m)
        if on_moving is not None:
            on_moving(f"arm not still yet ({window.motion_deg:.2f} deg, {1000 * window.motion_m:.2f} mm), "
                      "averaging again")
    status = client.status()
    ft_state = "connected" if status.ft_connected else (status.ft_error or "not connected")
    raise UserError(
        f"calibration pose {label}: no static window of {count} F/T samples within {timeout_s:g} s "
        f"(last window moved {last_motion[0]:.2f} deg / {1000 * last_motion[1]:.2f} mm, limits "
        f"{max_motion_deg:g} deg / {1000 * max_motion_m:g} mm; F/T: {ft_state})"
    )


def _collect(client, count: int, deadline: float, label: str) -> np.ndarray | None:
    """The next ``count`` cycle samples that carry an F/T sample (None at the deadline)."""
    reader = client.samples()
    chunks = []
    have = 0
    while have < count:
        if time.monotonic() > deadline:
            return None
        batch = reader.read()
        if len(batch) == 0:
            time.sleep(0.01)
            continue
        valid = batch[batch["ft_valid"] == 1]
        if np.any(valid["ft_saturated"]):
            raise UserError(
                f"calibration pose {label}: the F/T sensor saturated; the tool is too heavy for the sensor "
                "or something is pressing on it"
            )
        chunks.append(valid)
        have += len(valid)
    return np.concatenate(chunks)[:count]


class GuidedMotion(CheckedMotion):
    """The calibration's checked moves (appliance/motion.py) at the hold stiffness, with its
    speeds, link retries and reach corrections. ``say(index, label, message)`` reports
    retries and corrections of the pose being visited."""

    def __init__(self, app, settings: CalibrationSettings = CalibrationSettings(),
                 say: Callable[[int, str, str], None] | None = None):
        super().__init__(app, stiffness=settings.stiffness, damping=settings.damping, speed_m_s=settings.speed_m_s,
                         speed_rad_s=settings.speed_rad_s, min_move_s=0.5, link_retries=settings.link_retries,
                         reach_tolerance_m=settings.reach_tolerance_m, reach_tolerance_deg=settings.reach_tolerance_deg,
                         reach_corrections=settings.reach_corrections, connect_timeout_s=settings.timeout_s)
        self.settings = settings
        self._report = say or (lambda index, label, message: None)

    def move(self, T_goal: np.ndarray, what: str, index: int = 0, label: str = "") -> None:
        """Move to ``T_goal`` (4x4 of the reported frame in base, metres); ``what`` names it."""
        self.say = lambda message: self._report(index, label, message)
        self.move_to(T_goal, what)


class _Procedure:
    """One run of the guided calibration on a started, holding appliance."""

    def __init__(self, app, frames: WristFrames, settings: CalibrationSettings, progress: ProgressCallback | None):
        self.app = app
        self.client = app.client
        self.frames = frames
        self.settings = settings
        self.progress = progress or (lambda event: None)
        self.R_msr_sensor = frames.T_flange_sensor[:3, :3]
        self.pose_count = 0
        self.motion = GuidedMotion(app, settings, lambda index, label, message: self._say("move", index, label, message))

    def _say(self, stage: str, index: int, label: str, message: str) -> None:
        self.progress(Progress(stage, index, self.pose_count, label, message))

    def measured_pose(self) -> np.ndarray:
        return self.motion.measured_pose()

    # -- measurement --------------------------------------------------------
    def measure(self, index: int, label: str, R_target: np.ndarray) -> PoseMeasurement:
        s = self.settings
        self._say("measure", index, label, f"settling {s.settle_s:g} s, then averaging {s.samples} samples")
        time.sleep(s.settle_s)
        window = static_window(
            self.client, self.R_msr_sensor, s.samples, s.timeout_s, s.max_motion_deg, s.max_motion_m, label,
            on_moving=lambda message: self._say("measure", index, label, message),
        )
        return PoseMeasurement(
            label=label, R_base_sensor=window.R_base_sensor, wrench=average_window(window.wrenches, s.samples),
            target_error_deg=rotation_angle_deg(R_target, window.R_base_sensor),
            motion_deg=window.motion_deg, motion_m=window.motion_m,
        )

    # -- the whole run ------------------------------------------------------
    def run(self, data_dir: Path, sensor_serial: str, description: str, recording: str = "") -> CalibrationResult:
        s = self.settings
        T_start = self.measured_pose()
        T_centre = T_start.copy()
        T_centre[2, 3] += s.lift_m
        R_start_sensor = T_start[:3, :3] @ self.R_msr_sensor
        try:
            planned = plan_orientations(R_start_sensor, s.pattern, s.tilt_deg, s.poses, s.limits.max_condition_number)
        except CalibrationError as exc:
            raise UserError(str(exc)) from None
        self.pose_count = len(planned) + 1
        self._say("plan", 0, "start", f"{self.pose_count} orientations ({s.pattern}, tilt {s.tilt_deg:g} deg)")
        try:
            poses = self._visit(planned, T_centre, R_start_sensor)
        except UserError as exc:
            try:
                self._return(T_centre, T_start)
            except UserError as return_exc:
                raise UserError(f"{exc}; and the return to the start pose failed too: {return_exc}") from None
            raise
        self._return(T_centre, T_start)
        return self._fit_and_save(poses, data_dir, sensor_serial, description, recording)

    def _visit(self, planned: list[CalibrationOrientation], T_centre: np.ndarray,
               R_start_sensor: np.ndarray) -> list[PoseMeasurement]:
        s = self.settings
        if s.lift_m > 0.0:
            self._say("move", 0, "start", f"lifting {100 * s.lift_m:.0f} cm clear of the table")
            self.motion.move(T_centre, f"the lifted start pose ({s.lift_m:g} m up)", 0, "start")
        poses = [self.measure(0, "start", R_start_sensor)]
        for i, orientation in enumerate(planned, start=1):
            T_goal = T_centre.copy()
            T_goal[:3, :3] = self.frames.base_flange_for_sensor_rotation(orientation.rotation_base_sensor)
            self._say("move", i, orientation.label, f"tilting {orientation.tilt_deg:.0f} deg")
            self.motion.move(T_goal, f"pose {orientation.label}", i, orientation.label)
            poses.append(self.measure(i, orientation.label, orientation.rotation_base_sensor))
        return poses

    def _return(self, T_centre: np.ndarray, T_start: np.ndarray) -> None:
        self._say("return", self.pose_count, "start", "back to the start pose")
        if self.settings.lift_m > 0.0:
            self.motion.move(T_centre, "the lifted start pose", self.pose_count, "start")
        self.motion.move(T_start, "the start pose", self.pose_count, "start")

    def _fit_and_save(self, poses: list[PoseMeasurement], data_dir: Path, sensor_serial: str,
                      description: str, recording: str) -> CalibrationResult:
        limits = self.settings.limits
        self._say("fit", self.pose_count, "", f"fitting {len(poses)} orientations")
        rotations = np.stack([p.R_base_sensor for p in poses])
        wrenches = np.stack([p.wrench.mean for p in poses])
        try:
            load = fit_tool_load(rotations, wrenches, max_condition_number=limits.max_condition_number)
        except CalibrationError as exc:
            raise CalibrationRefused(f"calibration refused, not saved: {exc}", None, poses) from None
        problems = fit_quality_problems(load, limits)
        if problems:
            raise CalibrationRefused("calibration refused, not saved: " + "; ".join(problems), load, poses)
        try:
            record = save_calibration(calibration_dir(data_dir), load, self.frames, sensor_serial, limits, description,
                                      recording=recording)
        except CalibrationError as exc:
            raise CalibrationRefused(f"calibration not saved: {exc}", load, poses) from None
        reload = getattr(self.app, "load_calibration", None)
        if reload is not None:  # the running appliance compensates with the new file from now on
            reload()
        self._say("saved", self.pose_count, "", str(record.path))
        return CalibrationResult(tool_load=load, record=record, poses=poses)


def run_calibration(
    app,
    frames: WristFrames,
    data_dir: str | Path,
    settings: CalibrationSettings = CalibrationSettings(),
    progress: ProgressCallback | None = None,
    sensor_serial: str | None = None,
    description: str = "",
) -> CalibrationResult:
    """Run the guided calibration on a started appliance holding its pose.

    ``app`` is an :class:`appliance.service.Appliance` (its ``client`` and,
    when present, ``execute``); ``frames.T_flange_sensor`` is the sensor in
    the frame msr_cart_pos reports. Raises :class:`UserError` for bad
    settings, an unidentifiable plan (before moving), a rejected or aborted
    move, a pose that never comes to rest; :class:`CalibrationRefused` when
    the fit fails the quality limits (nothing saved). The arm returns to the
    start pose whenever it was moved.
    """
    problems = settings.problems()
    if problems:
        raise UserError("bad calibration settings: " + "; ".join(problems))
    status = app.client.status()
    if not status.ft_connected:
        raise UserError(f"no F/T sensor on the link: {status.ft_error or 'not connected'}")
    serial = sensor_serial if sensor_serial is not None else status.ft_serial
    procedure = _Procedure(app, frames, settings, progress)
    recorder = getattr(app, "recorder", None)
    if recorder is None or recorder.recording:
        return procedure.run(Path(data_dir), serial, description)
    episode = recorder.start_episode(
        "calibration", task="ft_calibration", metadata={"sensor_serial": serial, "ft_bias": np.asarray(app.ft_bias).tolist()},
        source=app.client.samples(),
    )
    outcome = {"outcome": "failed"}
    try:
        result = procedure.run(Path(data_dir), serial, description, str(episode.path))
        outcome = {"outcome": "saved", "calibration_file": str(result.record.path),
                   "calibration_id": result.record.calibration_id}
        return result
    except CalibrationRefused as refusal:
        outcome = {"outcome": "refused", "reason": str(refusal)}
        raise
    finally:
        recorder.stop(outcome)
