"""A minimal fake KRC for the link tests: a loopback UDP peer that sends
valid measurements built with the codec and reads the answers.

It keeps a tiny FRI state machine (MON -> CMD on the handshake's start
request once quality >= OK, CMD -> MON on a stop request) and, in CMD,
"tracks perfectly": the commanded Cartesian pose becomes the measured one
(unless ``track`` is off). Everything else is set by the test through
``msr``.
"""
from __future__ import annotations

import socket

import numpy as np

from drivers.fri import codec
from drivers.fri.codec import ControlMode, FriQuality, FriState
from drivers.fri.handshake import KrlHandshake
from drivers.types import SETPOINT_DTYPE

HOME_FRAME = np.array([1.0, 0.0, 0.0, 0.5, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.6])


class FakeKrc:
    def __init__(self, remote, handshake: KrlHandshake = KrlHandshake(), start_seq: int = 0, timeout_s: float = 2.0):
        self.remote = remote
        self.handshake = handshake
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(timeout_s)
        self.msr = codec.new_measurement()
        m = self.msr
        m["state"] = FriState.MON
        m["quality"] = FriQuality.PERFECT
        m["power"] = 0x7F
        m["control"] = ControlMode.CART_IMP
        m["desired_msr_sample_time"] = 0.001
        m["desired_cmd_sample_time"] = 0.001
        m["msr_cart_pos"] = HOME_FRAME
        m["cmd_cart_pos"] = HOME_FRAME
        m["msr_jnt_pos"] = np.linspace(0.1, 0.7, 7)
        m["cmd_jnt_pos"] = np.linspace(0.1, 0.7, 7)
        self.seq = start_seq
        self.auto_state = True  # follow the handshake
        self.track = True  # in CMD, the commanded pose becomes the measured pose
        self.time_s = 0.0
        self.last_command = None

    def close(self) -> None:
        self.sock.close()

    def send(self) -> int:
        """Send the current measurement; returns its sendSeqCount."""
        self.msr["send_seq"] = self.seq
        self.msr["timestamp"] = self.time_s
        self.sock.sendto(codec.encode(self.msr), self.remote)
        sent = self.seq
        self.seq = codec.next_seq(self.seq)
        self.time_s += float(self.msr["desired_msr_sample_time"])
        return sent

    def send_raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.remote)

    def receive(self) -> np.void:
        """The next command datagram, decoded (copied); applies the state machine."""
        data, _addr = self.sock.recvfrom(2048)
        cmd = codec.decode_command(data).copy()
        self.last_command = cmd
        self._react(cmd)
        return cmd

    def try_receive(self, timeout_s: float = 0.05):
        old = self.sock.gettimeout()
        self.sock.settimeout(timeout_s)
        try:
            return self.receive()
        except socket.timeout:
            return None
        finally:
            self.sock.settimeout(old)

    def _react(self, cmd) -> None:
        m, hs = self.msr, self.handshake
        if self.auto_state:
            request = hs.requested(cmd)
            state = int(m["state"])
            if state == FriState.MON and request == hs.start_value and int(m["quality"]) >= FriQuality.OK:
                m["state"] = FriState.CMD
                hs.set_ack(m, True)
            elif state == FriState.CMD and request == hs.stop_value:
                m["state"] = FriState.MON
                hs.set_ack(m, False)
        if int(m["state"]) == FriState.CMD and self.track:
            m["cmd_cart_pos"] = cmd["cart_pos"]
            m["cmd_cart_pos_fri_offset"] = 0.0
            m["msr_cart_pos"] = cmd["cart_pos"]


def frame(x=0.5, y=0.0, z=0.6, yaw=0.0):
    """A 12-float FRI frame rotated by yaw about z."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([c, -s, 0.0, x, s, c, 0.0, y, 0.0, 0.0, 1.0, z])


def trajectory(frames, dt=0.001, trajectory_id=1, tcp_ft=(0, 0, 0, 0, 0, 0), stiffness=(4000, 4000, 0, 200, 200, 200)):
    frames = np.atleast_2d(frames)
    points = np.zeros(len(frames), SETPOINT_DTYPE)
    points["trajectory_id"] = trajectory_id
    points["index"] = np.arange(len(frames))
    points["count"] = len(frames)
    points["t_s"] = np.arange(len(frames)) * dt
    points["cart_pos"] = frames
    points["tcp_ft"] = tcp_ft
    points["cart_stiffness"] = stiffness
    points["cart_damping"] = 0.7
    return points
