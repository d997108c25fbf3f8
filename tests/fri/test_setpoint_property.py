"""Property: whatever the sequence of link modes and KRC states, the commanded
pose and joints never step beyond the per-cycle bound while the KRC follows.

Hypothesis draws sequences of operator actions (monitor, hold, teach,
execute a far trajectory, one whose stream stalls, one that starts far from
the arm, e-stop, reset), KRC behaviour (MON/CMD, drives on/off, quality,
controller, a commanded pose or FRI offset that jumps near or far or turns,
a measured pose that jumps plausibly or implausibly or drifts every cycle, a contact force
beyond stop_force_n, perfect tracking on or off, lost datagrams, a silence
long enough to lose the link) and hostile datagrams (from a foreign socket;
forged from the KRC's own address with the next sequence number, one or a
run of them), and runs them against a real FriLink over loopback UDP; the
KRC's sequence counter crosses its u16 wrap in every run.

Every answer is judged against the measurement it answers (found by the
answer's reflSeqCount: a dropped or delayed datagram shifts which one that
is) and against the previous answer:

- while that measurement said the KRC follows (CMD, drives on),
  translation, rotation and each joint changed by at most the step bound;
- otherwise any larger change is a re-seed: exactly onto the KRC's own
  commanded pose (or joints), which agreed with the measured one, after the
  KRC had not followed for QUIET_CYCLES answered measurements in a row.

The foreign socket never gets an answer. Two hypothesis profiles: the
default suite draws 200 sequences; ``make soak`` (pytest -m slow) 5000.
No example database is written (database=None): a failure prints the
falsifying sequence, to be added as an @example.
"""
import math
import socket
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from drivers.fri import codec
from drivers.fri.codec import ControlMode, FriQuality, FriState
from drivers.fri.link import LinkConfig, TrajectoryState
from drivers.fri.safety import SafetyLimits
from drivers.fri.setpoint import AGREE_JOINT_RAD, AGREE_M, AGREE_RAD, QUIET_CYCLES
from drivers.fri.stats import Counter
from drivers.types import LinkMode
from tests.support.fri_fake_krc import frame, trajectory
from tests.support.link_bench import LinkBench

LIMITS = SafetyLimits()
F32 = 2e-6  # float32 on the wire
ROT_TOL = 1e-3  # acos near 1 of float32 rotations

COMMON = dict(deadline=None, database=None, print_blob=True, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("setpoint-default", max_examples=200, **COMMON)
settings.register_profile("setpoint-soak", max_examples=5000, **COMMON)

actions = st.one_of(
    st.tuples(st.just("mode"), st.sampled_from(
        ["monitor", "hold", "teach", "execute", "execute_stall", "execute_far", "estop", "reset"])),
    st.tuples(st.just("state"), st.sampled_from([FriState.MON, FriState.CMD])),
    st.tuples(st.just("power"), st.booleans()),
    st.tuples(st.just("quality"), st.sampled_from(list(FriQuality))),
    st.tuples(st.just("control"), st.sampled_from([ControlMode.CART_IMP, ControlMode.JNT_IMP, ControlMode.POSITION])),
    st.tuples(st.just("cmd_jump"), st.sampled_from([0.002, -0.003, 0.5, -0.2])),
    st.tuples(st.just("cmd_turn"), st.sampled_from([0.01, -0.015, 0.3])),
    st.tuples(st.just("offset_jump"), st.sampled_from([0.002, -0.004, 0.3])),
    st.tuples(st.just("cmd_joint_jump"), st.sampled_from([0.01, -0.3, 1.0])),
    st.tuples(st.just("msr_move"), st.sampled_from([0.0008, -0.0015, 0.3])),  # 0.3 m: implausible
    st.tuples(st.just("drift"), st.sampled_from([0.0, 0.0004, -0.0012])),  # measured pose m per cycle from now on
    st.tuples(st.just("contact"), st.booleans()),
    st.tuples(st.just("track"), st.booleans()),
    st.tuples(st.just("auto"), st.booleans()),
    st.tuples(st.just("lose"), st.sampled_from([1, 3, 300])),  # datagrams lost (300: beyond the allowed gap)
    st.tuples(st.just("silence"), st.sampled_from([0, 40, 30000])),  # link loss; then the sequence moved on
    st.tuples(st.just("foreign"), st.booleans()),  # True: the far MON pose, else a copy
    st.tuples(st.just("forged"), st.sampled_from([0.0, 0.003, 0.3])),  # MON from the KRC's address, cmd offset
    st.tuples(st.just("forged_run"), st.sampled_from([0.003, 0.3])),  # QUIET_CYCLES + 2 of them in a row
    st.tuples(st.just("cycles"), st.integers(1, 80)),
)


def _angle(a, b) -> float:
    ra, rb = a.reshape(3, 4)[:, :3], b.reshape(3, 4)[:, :3]
    return math.acos(max(-1.0, min(1.0, (float(np.trace(ra.T @ rb)) - 1.0) / 2.0)))


class Checker:
    """Judges each answer against the measurement it answers and the previous answer."""

    def __init__(self):
        self.last_pose = None
        self.last_joints = None
        self.quiet = 0
        self.bounded_cycles = 0
        self.reseeds = 0

    def check(self, cmd, msr) -> None:
        follows = int(msr["state"]) == FriState.CMD and int(msr["power"]) != 0
        pose = cmd["cart_pos"].astype(float)
        joints = cmd["jnt_pos"].astype(float)
        if self.last_pose is not None:
            step_m = float(np.linalg.norm(pose[[3, 7, 11]] - self.last_pose[[3, 7, 11]]))
            step_rad = _angle(self.last_pose, pose)
            step_q = float(np.abs(joints - self.last_joints).max())
            moved_pose = step_m > LIMITS.max_step_m + F32 or step_rad > LIMITS.max_step_rad + ROT_TOL
            moved_joints = step_q > LIMITS.max_joint_step_rad + F32
            if follows:
                assert not (moved_pose or moved_joints), ("a step beyond the bound while the KRC follows",
                                                          step_m, step_rad, step_q)
                self.bounded_cycles += 1
            elif moved_pose or moved_joints:
                assert self.quiet + 1 >= QUIET_CYCLES, "a jump without quiet cycles (this one included)"
                self.reseeds += 1
                if moved_pose:
                    krc_pose = (msr["cmd_cart_pos"] + msr["cmd_cart_pos_fri_offset"]).astype(float)
                    msr_pose = msr["msr_cart_pos"].astype(float)
                    np.testing.assert_allclose(pose, krc_pose, atol=F32, err_msg="a jump not onto the KRC's pose")
                    assert np.linalg.norm(krc_pose[[3, 7, 11]] - msr_pose[[3, 7, 11]]) <= AGREE_M + F32
                    assert _angle(krc_pose, msr_pose) <= AGREE_RAD + ROT_TOL
                if moved_joints:
                    krc_joints = (msr["cmd_jnt_pos"] + msr["cmd_jnt_pos_fri_offset"]).astype(float)
                    np.testing.assert_allclose(joints, krc_joints, atol=F32, err_msg="a jump not onto the KRC's joints")
                    assert np.abs(krc_joints - msr["msr_jnt_pos"].astype(float)).max() <= AGREE_JOINT_RAD + F32
        self.quiet = 0 if follows else self.quiet + 1
        self.last_pose, self.last_joints = pose, joints


class Session:
    """The link, the fake KRC, a foreign socket and the checker, stepped in lockstep."""

    def __init__(self):
        self.bench = LinkBench(LinkConfig(listen_port=0, limits=LIMITS))
        self.bench.krc.seq = 0x10000 - 36  # every sequence crosses the u16 wrap of sendSeqCount
        self.foreign = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.foreign.bind(("127.0.0.1", 0))
        self.foreign.setblocking(False)
        self.checker = Checker()
        self.sent = {}  # sendSeqCount -> the measurement sent with it (from the KRC's address)
        self.drift_m = 0.0  # the measured pose moves this far along y every cycle (a person pushing)
        # what the answered cycles went through, each run of equal values once
        self.fri_states: list[FriState] = []
        self.modes: list[LinkMode] = []
        self.trajectory_states: list[TrajectoryState] = []

    def close(self) -> None:
        self.foreign.close()
        self.bench.close()

    def send(self, msr) -> None:
        """A datagram from the KRC's address (``msr`` with its send_seq set)."""
        self.sent[int(msr["send_seq"])] = msr.copy()
        self.bench.krc.send_raw(codec.encode(msr))

    def poll(self) -> bool:
        """One link cycle; an answer is read and checked against what it answers."""
        if not self.bench.link.poll():
            return False
        cmd = self.bench.krc.receive()
        msr = self.sent.pop(int(cmd["refl_seq"]))
        self.checker.check(cmd, msr)
        link = self.bench.link
        for seen, now in ((self.fri_states, FriState(int(msr["state"]))), (self.modes, link.mode),
                          (self.trajectory_states, link.trajectory_state)):
            if not seen or seen[-1] != now:
                seen.append(now)
        return True

    def run(self, n: int) -> None:
        krc, m = self.bench.krc, self.bench.krc.msr
        for _ in range(n):
            m["msr_cart_pos"][7] += self.drift_m
            self.sent[krc.send()] = m.copy()
            self.poll()
            # an implausible measured pose is dropped; the KRC then reports a sane one again
            if abs(float(m["msr_cart_pos"][7])) > 0.1:
                m["msr_cart_pos"][7] = 0.0

    def apply(self, action) -> int:
        """Apply one action; returns the cycles to run after it."""
        kind, value = action
        link, krc, m = self.bench.link, self.bench.krc, self.bench.krc.msr
        if kind == "mode":
            if value == "estop":
                link.estop()
            elif value == "reset":
                link.reset()
            elif value.startswith("execute"):
                self._execute(value)
            else:
                link.set_mode({"monitor": LinkMode.MONITOR, "hold": LinkMode.HOLD, "teach": LinkMode.TEACH}[value])
        elif kind == "state":
            m["state"] = value
        elif kind == "power":
            m["power"] = 0x7F if value else 0
        elif kind == "quality":
            m["quality"] = value
        elif kind == "control":
            m["control"] = value
        elif kind == "cmd_jump":
            m["cmd_cart_pos"][3] += value
        elif kind == "cmd_turn":
            c, s = math.cos(value), math.sin(value)
            f = m["cmd_cart_pos"].astype(float).reshape(3, 4)
            f[:, :3] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ f[:, :3]
            m["cmd_cart_pos"] = f.ravel()
        elif kind == "offset_jump":
            m["cmd_cart_pos_fri_offset"][3] += value
        elif kind == "cmd_joint_jump":
            m["cmd_jnt_pos"][2] = np.clip(m["cmd_jnt_pos"][2] + value, -2.9, 2.9)
        elif kind == "msr_move":
            m["msr_cart_pos"][7] += value
        elif kind == "drift":
            self.drift_m = value
        elif kind == "contact":
            m["est_ext_tcp_ft"][2] = 1.25 * LIMITS.stop_force_n if value else 0.0
        elif kind == "track":
            krc.track = value
        elif kind == "auto":
            krc.auto_state = value
        elif kind == "lose":
            krc.seq = (krc.seq + value) & 0xFFFF
        elif kind == "silence":
            self._silence(value)
        elif kind == "foreign":
            self._foreign(value)
        elif kind == "forged":
            self._forged(value)
        elif kind == "forged_run":
            for _ in range(QUIET_CYCLES + 2):
                self._forged(value)
                self.poll()
        return value if kind == "cycles" else 1

    def _execute(self, how: str) -> None:
        link, m = self.bench.link, self.bench.krc.msr
        here = m["msr_cart_pos"].astype(float)
        if how == "execute_far":  # a first point 0.3 m from the arm: the link ramps, never jumps
            here = frame(x=here[3] - 0.3, y=here[7], z=here[11])
        far = frame(x=here[3] + 0.05, y=here[7] - 0.03, z=here[11] + 0.02, yaw=0.3)
        points = trajectory(np.linspace(here, far, 60), trajectory_id=link.trajectory_progress[0] + 1)
        cursor = self.bench.setpoints.write_count
        # a stalled stream: 20 of the 60 announced points arrive, then none (the watchdog holds)
        self.bench.setpoints.push_many(points[:20] if how == "execute_stall" else points)
        link.start_trajectory(int(points["trajectory_id"][0]), cursor, len(points))

    def _silence(self, skipped: int) -> None:
        """The KRC goes quiet beyond link_loss_timeout_s, then resumes
        ``skipped`` sequence numbers later. The link's idle check is called
        with a clock that far ahead (what poll() does on every receive
        timeout), so a silence costs no wall time."""
        self.poll()  # one receive timeout (or a datagram still queued)
        link = self.bench.link
        assert link.check_link_loss(time.monotonic() + 1.5 * LIMITS.link_loss_timeout_s)
        krc = self.bench.krc
        krc.seq = (krc.seq + skipped) & 0xFFFF

    def _foreign(self, far: bool) -> None:
        """What the issue's tester sent from another local socket."""
        bad = self.bench.krc.msr.copy()
        if far:
            bad["state"] = FriState.MON
            bad["cmd_cart_pos"][3] += 0.5
        self.foreign.sendto(codec.encode(bad), self.bench.link.address)

    def _forged(self, offset_m: float) -> None:
        """One MON measurement forged with the KRC's own source address and the
        next sequence number, its commanded pose ``offset_m`` from the arm."""
        krc = self.bench.krc
        bad = krc.msr.copy()
        bad["send_seq"] = krc.seq
        krc.seq = codec.next_seq(krc.seq)
        bad["state"] = FriState.MON
        bad["cmd_cart_pos"] = bad["msr_cart_pos"]
        bad["cmd_cart_pos_fri_offset"] = 0.0
        bad["cmd_cart_pos"][3] += offset_m
        self.send(bad)

    def assert_foreign_never_answered(self) -> None:
        try:
            data = self.foreign.recv(4096)
        except BlockingIOError:
            return
        raise AssertionError(f"the link answered a foreign sender ({len(data)} bytes)")


def check_sequence(sequence) -> Session:
    """Run ``sequence`` against a fresh link, checking every answer; the
    session (closed) keeps the checker, the link's counters and the runs of
    FRI states, modes and trajectory states it went through."""
    session = Session()
    try:
        session.run(3)
        for action in sequence:
            session.run(session.apply(action))
        session.run(30)
        session.assert_foreign_never_answered()
        session.counters = {c: session.bench.link.stats.get(c) for c in Counter}
        return session
    finally:
        session.close()


# Found on main: the foreign datagram cost the link one poll, so from then on
# each answer was for the measurement before the one last sent; the old
# checker paired it with the wrong one and took a legal re-seed (drives off,
# the KRC's pose 2 mm from the arm, after 10 quiet cycles) for a jump.
FOREIGN_SHIFT = [("mode", "monitor"), ("mode", "monitor"), ("mode", "monitor"), ("power", False),
                 ("foreign", False), ("mode", "hold"), ("cmd_jump", 0.002)]


# The rules, each once for sure (random sequences reach some of them rarely):
# a forged MON datagram between CMD ones, after a long MON before CMD, must
# not re-seed (the quiet count restarts while commanding);
FORGED_MON_IN_CMD = [("cycles", 12), ("mode", "hold"), ("cycles", 20), ("forged", 0.003), ("cycles", 5)]
# MON -> CMD -> MON -> CMD with the KRC's own command moving while in MON;
MON_CMD_MON = [("mode", "hold"), ("cycles", 20), ("mode", "monitor"), ("cycles", 5), ("cmd_jump", 0.002),
               ("cycles", 15), ("cmd_turn", 0.01), ("cycles", 15), ("mode", "hold"), ("cycles", 20)]
# a link loss while executing, the arm elsewhere when the KRC returns;
LOSS_IN_EXECUTE = [("mode", "hold"), ("cycles", 20), ("mode", "execute"), ("cycles", 20), ("track", False),
                   ("silence", 40), ("msr_move", -0.0015), ("cycles", 40)]
# a contact force beyond stop_force_n while executing, then reset and a stalled stream.
ESTOP_IN_EXECUTE = [("mode", "hold"), ("cycles", 20), ("mode", "execute"), ("cycles", 10), ("contact", True),
                    ("cycles", 10), ("contact", False), ("mode", "reset"), ("cycles", 10),
                    ("mode", "execute_stall"), ("cycles", 80)]


@settings(settings.get_profile("setpoint-default"))
@given(st.lists(actions, min_size=1, max_size=40))
@example(FOREIGN_SHIFT)
@example(FORGED_MON_IN_CMD)
@example(MON_CMD_MON)
@example(LOSS_IN_EXECUTE)
@example(ESTOP_IN_EXECUTE)
def test_no_commanded_step_beyond_the_bound_while_the_krc_follows(sequence):
    check_sequence(sequence)


@pytest.mark.slow
@settings(settings.get_profile("setpoint-soak"))
@given(st.lists(actions, min_size=1, max_size=40))
def test_no_commanded_step_beyond_the_bound_while_the_krc_follows_soak(sequence):
    check_sequence(sequence)


def test_the_foreign_shift_case_takes_the_re_seed_path():
    """The falsifying example keeps testing what it found: answers one
    measurement late, drives off, the KRC's pose within AGREE_M of the arm;
    the link mirrors it by re-seeds (every cycle: the fake KRC's late
    tracking alternates its commanded pose by 2 mm), never while it follows."""
    session = check_sequence(FOREIGN_SHIFT)
    assert session.checker.reseeds > 0
    assert session.counters[Counter.FOREIGN_DATAGRAMS] == 1


def test_the_rule_examples_reach_what_they_name():
    """Each explicit example goes where its comment says (else it tests nothing)."""
    forged = check_sequence(FORGED_MON_IN_CMD)
    assert forged.fri_states == [FriState.MON, FriState.CMD, FriState.MON, FriState.CMD]
    assert forged.checker.reseeds == 0 and forged.checker.bounded_cycles > 20

    mon_cmd_mon = check_sequence(MON_CMD_MON)
    assert mon_cmd_mon.fri_states == [FriState.MON, FriState.CMD, FriState.MON, FriState.CMD]
    assert mon_cmd_mon.modes == [LinkMode.MONITOR, LinkMode.HOLD, LinkMode.MONITOR, LinkMode.HOLD]

    loss = check_sequence(LOSS_IN_EXECUTE)
    assert loss.counters[Counter.LINK_LOSSES] == 1
    assert TrajectoryState.ABORTED_LINK_LOSS in loss.trajectory_states
    assert loss.modes[-1] == LinkMode.HOLD and loss.fri_states[-1] == FriState.CMD

    estop = check_sequence(ESTOP_IN_EXECUTE)
    assert estop.counters[Counter.ESTOPS] == 1 and estop.counters[Counter.WATCHDOG_HOLDS] == 1
    assert estop.modes == [LinkMode.MONITOR, LinkMode.HOLD, LinkMode.EXECUTE, LinkMode.STOPPED, LinkMode.HOLD,
                           LinkMode.EXECUTE, LinkMode.HOLD]
    assert estop.trajectory_states[-1] == TrajectoryState.ABORTED_WATCHDOG
