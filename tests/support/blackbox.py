"""The emulator as a black box in a process of its own, and an appliance.toml for a real KRC pointed at it.

Only what a lab knows goes into the configuration: where the link listens, the F/T sensor's bus
(socketcand host and port), the sensor's mounting on the wrist (the lab's drawing; here read off
the emulator's model, as a lab reads it off its tool's drawing), the balance's serial port (printed
by the emulator at start). Nothing tells the appliance where the board lies.
"""
from __future__ import annotations

import re
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[2]
BOARD_TOP_Z_M = 0.03  # sim/models/scene_planing.xml: board body at z 0.015, half-height 0.015
# The scene's board (sim/models/scene_planing.xml): centre (0.55, 0) m, 0.26 m across along base x,
# 0.58 m along the grain along base y; the emulator's start pose parks the plane over its middle,
# toe along +y.
BOARD_CENTRE_XY_M = (0.55, 0.0)
BOARD_LENGTH_M = 0.58
BOARD_WIDTH_M = 0.26


def free_udp_port() -> int:
    from appliance.service import free_udp_port as free

    return free("127.0.0.1")


class BlackBoxEmulator:
    """`appliance emulator --black-box` in a subprocess; the addresses it prints."""

    def __init__(self, remote_port: int, *extra: str, lockstep: bool = True, board: str = "A",
                 operator: bool = False):
        argv = [sys.executable, "-m", "appliance.cli", "emulator", "--black-box", "--remote",
                f"127.0.0.1:{remote_port}", "--ft-port", "0", "--board", board, *extra]
        if lockstep:
            argv.append("--lockstep")
        if operator:
            argv += ["--operator-port", "0"]
        self.process = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
        self.lines: list[str] = []
        self.ft_port = None
        self.scale_device = None
        self.operator_port = None  # the operator's hands (--operator-port): the test's, never the appliance's
        for line in self.process.stdout:
            self.lines.append(line)
            match = re.search(r"F/T sensor \(socketcand\) 127\.0\.0\.1:(\d+)", line)
            if match:
                self.ft_port = int(match.group(1))
            match = re.search(r"lab balance \(MT-SICS.*\) on (\S+)", line)
            if match:
                self.scale_device = match.group(1)
            match = re.search(r"operator's hands on 127\.0\.0\.1:(\d+)", line)
            if match:
                self.operator_port = int(match.group(1))
            if "black box" in line:
                break
        if self.ft_port is None or self.scale_device is None:
            self.process.kill()
            raise RuntimeError("the black-box emulator did not start: " + "".join(self.lines)
                               + self.process.stderr.read())
        self._drain = threading.Thread(target=self._drain_output, daemon=True)
        self._drain.start()

    def _drain_output(self) -> None:
        for line in self.process.stdout:
            self.lines.append(line)

    def stop(self) -> str:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._drain.join(2.0)
        return "".join(self.lines)


class OperatorHand:
    """The lab operator's hand on the plane (the black box's --operator-port): guides the arm in
    teach mode the way a person does (sim/demonstrator.py EmulatedHand), for teaching corners."""

    def __init__(self, emulator: BlackBoxEmulator):
        from sim.control import EmulatorControl

        assert emulator.operator_port is not None, "start the BlackBoxEmulator with operator=True"
        self.control = EmulatorControl("127.0.0.1", emulator.operator_port, timeout_s=5.0)

    def tcp_m(self) -> np.ndarray:
        return np.asarray(self.control.call("hand_state")["tcp_pose"], dtype=float).reshape(4, 4)[:3, 3]

    def guide_to(self, position_m, timeout_s: float = 120.0, tolerance_m: float = 0.001,
                 speed_m_s: float = 0.15) -> np.ndarray:
        """Lead the plane's tcp to ``position_m`` (base, m) at a person's pace (a minimum-jerk move
        of about ``speed_m_s``), holding the orientation it has; returns where it came to rest
        (the hand still holding it there). A hand that pulled the whole way at once would drag the
        arm faster than it can move, and the link rightly drops such measurements as implausible.
        ``timeout_s`` is wall-clock time: the lockstep emulator runs at the link's pace, a fraction
        of real time on a loaded machine."""
        import time

        pose = np.asarray(self.control.call("hand_state")["tcp_pose"], dtype=float).reshape(4, 4)
        offset = np.asarray(position_m, dtype=float) - pose[:3, 3]
        duration_s = max(1.0, float(np.linalg.norm(offset)) / speed_m_s)
        self.control.call("hand_programme", orientation=pose[:3, :3].tolist(), phases=[
            {"name": "lead", "kind": "move", "duration_s": duration_s, "start": "tcp",
             "offset_m": [float(v) for v in offset], "stiffness_n_m": [400.0] * 3},
            # then held still over the spot, firmer (the arm's joint friction leaves ~1 mm at 400 N/m)
            {"name": "hold", "kind": "hold", "duration_s": 3600.0, "stiffness_n_m": [1500.0] * 3}])
        deadline = time.monotonic() + timeout_s
        last = self.tcp_m()
        while time.monotonic() < deadline:
            time.sleep(0.3)
            now = self.tcp_m()
            if np.linalg.norm(now - np.asarray(position_m)) < tolerance_m and np.linalg.norm(now - last) < 2e-4:
                return now
            last = now
        raise AssertionError(f"the hand did not bring the tcp to {position_m} (at {last})")

    def release(self) -> None:
        self.control.call("hand_set", release=True)

    def close(self) -> None:
        self.control.close()


def sensor_pose_in_robot_frame() -> list[float]:
    """The F/T sensor's pose in the TCP frame: x y z (m) + rotation vector (rad)."""
    from appliance.calibration_procedure import emulator_wrist_frames

    T = emulator_wrist_frames("planing").T_flange_sensor
    return [float(v) for v in np.concatenate([T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_rotvec()])]


def krc_config(path: Path, listen_port: int, emulator: BlackBoxEmulator, *, scale: bool = True,
               panel_port: int = 0) -> Path:
    """appliance.toml for hardware = "krc" against ``emulator``."""
    pose = ", ".join(f"{v:.9f}" for v in sensor_pose_in_robot_frame())
    text = f"""
[robot]
hardware = "krc"
listen_host = "127.0.0.1"
listen_port = {listen_port}

[sensor]
protocol = "netcanoem"
interface = "socketcand"
channel = "can0"
host = "127.0.0.1"
port = {emulator.ft_port}
pose_in_robot_frame = [{pose}]

[limits]
link_loss_timeout_s = 1.0
watchdog_timeout_s = 0.5

[panel]
port = {panel_port}
"""
    if scale:
        text += f'\n[scale]\nport = "{emulator.scale_device}"\nstable_timeout_s = 10.0\nload_timeout_s = 8.0\n'
    path.write_text(text)
    return path
