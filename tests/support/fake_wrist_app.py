"""An in-process stand-in for the appliance: a rigid arm that reaches every
commanded pose at once, carrying a known tool on a noisy sensor.

Only what appliance/calibration_procedure.py uses: ``client.status()``,
``client.samples()`` (a reader of CYCLE_SAMPLE_DTYPE batches) and
``execute(points, timeout_s)``. Units: metres, kg, N, N*m.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from appliance.errors import UserError
from calibration.frames import WristFrames, invert_transform, make_transform
from calibration.tool_load import GRAVITY_BASE_MPS2
from drivers.fri.link import TrajectoryState
from drivers.fri.safety import SafetyLimits
from drivers.types import CYCLE_SAMPLE_DTYPE

# Sensor 8 cm above the reported (TCP) frame, z flipped: like the emulator's plane.
T_MSR_SENSOR = make_transform(Rotation.from_euler("y", 180, degrees=True).as_matrix(), [0.0, 0.0, 0.08])
FRAMES = WristFrames(T_flange_sensor=T_MSR_SENSOR, T_sensor_tool=invert_transform(T_MSR_SENSOR))
NOISE_STD = np.array([0.02, 0.02, 0.05, 0.0005, 0.0005, 0.0005])  # Mini45, one sample


@dataclass
class Tool:
    mass_kg: float = 1.5
    com_sensor_m: np.ndarray = field(default_factory=lambda: np.array([0.004, -0.002, 0.06]))
    force_bias_n: np.ndarray = field(default_factory=lambda: np.array([2.4, -1.7, 5.2]))
    torque_bias_nm: np.ndarray = field(default_factory=lambda: np.array([0.06, -0.02, 0.014]))

    def wrench(self, R_base_sensor: np.ndarray) -> np.ndarray:
        weight = self.mass_kg * (R_base_sensor.T @ np.asarray(GRAVITY_BASE_MPS2))
        return np.concatenate((self.force_bias_n + weight, self.torque_bias_nm + np.cross(self.com_sensor_m, weight)))


@dataclass
class Status:
    msr_cart_pos: np.ndarray
    ft_connected: bool = True
    ft_serial: str = "FT-FAKE-1"
    ft_error: str = ""
    error: str = ""
    trajectory_state: TrajectoryState = TrajectoryState.DONE
    commanding: bool = True
    joint_space: bool = False


class FakeClient:
    def __init__(self, arm: "FakeWristApp"):
        self._arm = arm
        self.limits = SafetyLimits()  # the link's defaults: what a checked move is planned within
        self.max_speeds = self.limits.setpoint_speeds(0.001)  # a 1 kHz KRC

    def status(self) -> Status:
        arm = self._arm
        return Status(msr_cart_pos=arm.pose[:3, :].reshape(12).copy(), ft_connected=arm.ft_connected,
                      trajectory_state=arm.trajectory_state, commanding=arm.commanding)

    def samples(self) -> "FakeReader":
        return FakeReader(self._arm)


class FakeReader:
    """Each read() is one batch of 50 cycles, every other one with an F/T sample."""

    BATCH = 50

    def __init__(self, arm: "FakeWristApp"):
        self._arm = arm

    def read(self) -> np.ndarray:
        arm = self._arm
        batch = np.zeros(self.BATCH, CYCLE_SAMPLE_DTYPE)
        poses = np.repeat(arm.pose[None], self.BATCH, axis=0)
        if arm.wobble_rad:
            angles = arm.rng.normal(0.0, arm.wobble_rad, size=(self.BATCH, 3))
            poses[:, :3, :3] = Rotation.from_rotvec(angles).as_matrix() @ arm.pose[:3, :3]
        batch["msr_cart_pos"] = poses[:, :3, :].reshape(self.BATCH, 12)
        batch["ft_valid"][::2] = 1
        R_bs = arm.pose[:3, :3] @ FRAMES.T_flange_sensor[:3, :3]
        extra = arm.extra_wrench.get(arm.moves_done, np.zeros(6))
        batch["ft_wrench"] = arm.tool.wrench(R_bs) + extra + arm.rng.normal(0.0, NOISE_STD, (self.BATCH, 6))
        batch["ft_saturated"] = arm.saturated
        return batch


class FakeWristApp:
    """``extra_wrench``: {moves done so far: wrench added to the readings while there}."""

    def __init__(self, tool: Tool | None = None, seed: int = 0):
        self.tool = tool or Tool()
        self.rng = np.random.default_rng(seed)
        self.pose = np.eye(4)
        self.pose[:3, 3] = (0.55, 0.0, 0.08)
        self.start_pose = self.pose.copy()
        self.client = FakeClient(self)
        self.executed: list[np.ndarray] = []
        self.moves_done = 0
        self.extra_wrench: dict[int, np.ndarray] = {}
        self.wobble_rad = 0.0
        self.saturated = 0
        self.ft_connected = True
        self.refuse_move_number: int | None = None  # this move (0 = first) is refused
        self.refuse_repeatedly = False  # ... and every one after it
        self.link_abort_move_numbers: set[int] = set()  # these attempts end with the KRC leaving CMD
        self.short_move_numbers: set[int] = set()  # these attempts stop half way
        self.blocked = False  # every move stops half way
        self.trajectory_state = TrajectoryState.IDLE
        self.attempts = 0
        self.modes: list[str] = []
        self.commanding = True  # the KRC in CMD
        self.reloaded = 0

    def set_mode(self, mode: str) -> None:
        self.modes.append(mode)
        self.commanding = True

    def wait_connected(self, timeout_s: float = 10.0) -> None:
        pass

    def load_calibration(self) -> None:
        self.reloaded += 1

    def execute(self, points: np.ndarray, timeout_s: float | None = None):
        self.attempts += 1
        if self.attempts - 1 in self.link_abort_move_numbers:
            self.trajectory_state = TrajectoryState.ABORTED_FRI
            self.commanding = False
            raise UserError("motion stopped early (aborted_fri); the robot holds")
        if self.refuse_move_number is not None and self.refuse_move_number <= len(self.executed):
            if not self.refuse_repeatedly:
                self.refuse_move_number = None
            raise UserError("motion refused: trajectory rejected: workspace z max = 1.4 at point 9 (limit 1.3 m)")
        self.executed.append(points)
        self.trajectory_state = TrajectoryState.DONE
        end = len(points) - 1
        if self.blocked or self.attempts - 1 in self.short_move_numbers:
            end = len(points) // 2
        self.pose = np.eye(4)
        self.pose[:3, :] = points["cart_pos"][end].reshape(3, 4)
        self.moves_done += 1
        return self.client.status()
