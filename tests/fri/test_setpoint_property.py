"""Property: whatever the sequence of link modes and KRC states, the commanded
pose and joints never step beyond the per-cycle bound while the KRC follows.

Hypothesis draws sequences of operator actions (monitor, hold, teach,
execute a far trajectory, e-stop, reset), KRC behaviour (MON/CMD, drives
on/off, controller, a commanded pose that jumps near or far, a measured pose
that drifts plausibly or jumps implausibly, perfect tracking on or off) and
foreign datagrams, and runs them against a real FriLink over loopback UDP.
Every answer is checked against the previous one:

- while the measurement said the KRC follows (CMD, drives on), translation,
  rotation and each joint changed by at most the step bound;
- otherwise any larger change is a re-seed: exactly onto the KRC's own
  commanded pose, which agreed with the measured one, after the KRC had not
  followed for QUIET_CYCLES measurements in a row.
"""
import math
import socket

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drivers.fri import codec
from drivers.fri.codec import ControlMode, FriState
from drivers.fri.link import LinkConfig
from drivers.fri.safety import SafetyLimits
from drivers.fri.setpoint import AGREE_M, QUIET_CYCLES
from drivers.types import LinkMode
from tests.support.fri_fake_krc import frame, trajectory
from tests.support.link_bench import LinkBench

LIMITS = SafetyLimits()
F32 = 2e-6  # float32 on the wire

actions = st.one_of(
    st.tuples(st.just("mode"), st.sampled_from(["monitor", "hold", "teach", "execute", "estop", "reset"])),
    st.tuples(st.just("state"), st.sampled_from([FriState.MON, FriState.CMD])),
    st.tuples(st.just("power"), st.booleans()),
    st.tuples(st.just("control"), st.sampled_from([ControlMode.CART_IMP, ControlMode.JNT_IMP, ControlMode.POSITION])),
    st.tuples(st.just("cmd_jump"), st.sampled_from([0.002, -0.003, 0.5, -0.2])),
    st.tuples(st.just("cmd_joint_jump"), st.sampled_from([0.01, -0.3, 1.0])),
    st.tuples(st.just("msr_move"), st.sampled_from([0.0008, -0.0008, 0.3])),
    st.tuples(st.just("track"), st.booleans()),
    st.tuples(st.just("auto"), st.booleans()),
    st.tuples(st.just("foreign"), st.just(True)),
    st.tuples(st.just("cycles"), st.integers(1, 25)),
)


def _angle(a, b) -> float:
    ra, rb = a.reshape(3, 4)[:, :3], b.reshape(3, 4)[:, :3]
    return math.acos(max(-1.0, min(1.0, (float(np.trace(ra.T @ rb)) - 1.0) / 2.0)))


class Checker:
    def __init__(self):
        self.last_pose = None
        self.last_joints = None
        self.quiet = 0
        self.bounded_cycles = 0

    def check(self, follows: bool, cmd, msr) -> None:
        pose = cmd["cart_pos"].astype(float)
        joints = cmd["jnt_pos"].astype(float)
        if self.last_pose is not None:
            step_m = float(np.linalg.norm(pose[[3, 7, 11]] - self.last_pose[[3, 7, 11]]))
            step_rad = _angle(self.last_pose, pose)
            step_q = float(np.abs(joints - self.last_joints).max())
            within = (step_m <= LIMITS.max_step_m + F32 and step_rad <= LIMITS.max_step_rad + 1e-3
                      and step_q <= LIMITS.max_joint_step_rad + F32)
            if follows:
                assert within, (step_m, step_rad, step_q)
                self.bounded_cycles += 1
            elif not within:
                krc_pose = (msr["cmd_cart_pos"] + msr["cmd_cart_pos_fri_offset"]).astype(float)
                krc_joints = (msr["cmd_jnt_pos"] + msr["cmd_jnt_pos_fri_offset"]).astype(float)
                assert self.quiet + 1 >= QUIET_CYCLES, "a jump without quiet cycles (this one included)"
                moved_pose = step_m > LIMITS.max_step_m + F32 or step_rad > LIMITS.max_step_rad + 1e-3
                if moved_pose:
                    np.testing.assert_allclose(pose, krc_pose, atol=F32)
                    assert np.linalg.norm(krc_pose[[3, 7, 11]] - msr["msr_cart_pos"][[3, 7, 11]]) <= AGREE_M + F32
                if step_q > LIMITS.max_joint_step_rad + F32:
                    np.testing.assert_allclose(joints, krc_joints, atol=F32)
        self.quiet = 0 if follows else self.quiet + 1
        self.last_pose, self.last_joints = pose, joints


def _apply(bench: LinkBench, action, foreign: socket.socket) -> int:
    """Apply one action; returns the cycles to run after it."""
    kind, value = action
    link, krc, m = bench.link, bench.krc, bench.krc.msr
    if kind == "mode":
        if value == "estop":
            link.estop()
        elif value == "reset":
            link.reset()
        elif value == "execute":
            here = m["msr_cart_pos"].astype(float)
            far = frame(x=here[3] + 0.05, y=here[7] - 0.03, z=here[11] + 0.02, yaw=0.3)
            points = trajectory(np.linspace(here, far, 60), trajectory_id=link.trajectory_progress[0] + 1)
            cursor = bench.setpoints.write_count
            bench.setpoints.push_many(points)
            link.start_trajectory(int(points["trajectory_id"][0]), cursor, len(points))
        else:
            link.set_mode({"monitor": LinkMode.MONITOR, "hold": LinkMode.HOLD, "teach": LinkMode.TEACH}[value])
    elif kind == "state":
        m["state"] = value
    elif kind == "power":
        m["power"] = 0x7F if value else 0
    elif kind == "control":
        m["control"] = value
    elif kind == "cmd_jump":
        m["cmd_cart_pos"][3] += value
    elif kind == "cmd_joint_jump":
        m["cmd_jnt_pos"][2] = np.clip(m["cmd_jnt_pos"][2] + value, -2.9, 2.9)
    elif kind == "msr_move":
        m["msr_cart_pos"][7] += value
    elif kind == "track":
        krc.track = value
    elif kind == "auto":
        krc.auto_state = value
    elif kind == "foreign":
        foreign.sendto(codec.encode(m), link.address)
    return value if kind == "cycles" else 1


def _run(bench: LinkBench, checker: Checker, n: int) -> None:
    for _ in range(n):
        m = bench.krc.msr
        follows = int(m["state"]) == FriState.CMD and int(m["power"]) != 0
        sent = m.copy()
        bench.krc.send()
        if bench.link.poll():
            checker.check(follows, bench.krc.receive(), sent)
        # an implausible measured pose is dropped; the KRC then reports a sane one again
        if abs(float(m["msr_cart_pos"][7])) > 0.1:
            m["msr_cart_pos"][7] = 0.0


@settings(max_examples=120, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(actions, min_size=1, max_size=40))
def test_no_commanded_step_beyond_the_bound_while_the_krc_follows(sequence):
    bench = LinkBench(LinkConfig(listen_port=0, limits=LIMITS))
    foreign = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    foreign.bind(("127.0.0.1", 0))
    try:
        checker = Checker()
        _run(bench, checker, 3)
        for action in sequence:
            _run(bench, checker, _apply(bench, action, foreign))
        _run(bench, checker, 30)
    finally:
        foreign.close()
        bench.close()
