"""The emulator over real loopback UDP, against a minimal FRI remote written here."""
import socket
import threading
import time

import numpy as np
import pytest

from drivers.fri.codec import (
    FLAGS_FOR_CONTROL,
    MSR_SIZE,
    ControlMode,
    FriQuality,
    FriState,
    decode_measurement,
    encode,
    mirror_current_command,
    new_command,
    next_seq,
)
from drivers.fri.handshake import KrlHandshake
from sim.control import EmulatorControl, EmulatorControlError
from sim.emulator import EmulatorConfig, EmulatorError, EmulatorProcess
from sim.emulator.cycle import LOCKSTEP_PROBE_S
from sim.faults import FaultConfig
from sim.krc import KrcConfig, KrcError
from sim.krc_quality import GradeThresholds, QualityConfig

HS = KrlHandshake()


def tolerant_krc(**kw) -> KrcConfig:
    """Grading that a Python remote on a shared 2-core test machine meets reliably."""
    quality = QualityConfig.for_cycle(
        0.001,
        ok=GradeThresholds(min_answer_rate=0.85, max_latency_s=0.9e-3, max_jitter_s=1e-3, max_miss_rate=0.3),
        min_samples=50,
    )
    return KrcConfig(quality=quality, **kw)


class MiniRemote:
    """The remote side of FRI reduced to its duties: answer, mirror, fitting flags, handshake."""

    def __init__(self, port: int = 0):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(2.0)
        self.cmd = new_command()
        self.seq = 0
        self.edit = None
        self.received = 0

    @property
    def address(self):
        return self.sock.getsockname()

    def answer_one(self):
        data, addr = self.sock.recvfrom(4096)
        assert len(data) == MSR_SIZE
        msr = decode_measurement(data)
        self.received += 1
        self.sock.sendto(self.answer(msr), addr)
        return msr

    def answer(self, msr) -> bytes:
        """The command answering ``msr``."""
        c = self.cmd
        self.seq = next_seq(self.seq)
        c["send_seq"] = self.seq
        c["refl_seq"] = msr["send_seq"]
        mirror_current_command(msr, c)
        c["cmd_flags"] = int(FLAGS_FOR_CONTROL[ControlMode(int(msr["control"]))])
        if self.edit:
            self.edit(msr, c)
        return encode(c)

    def run_until(self, predicate, timeout_s=3.0):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msr = self.answer_one()
            if predicate(msr):
                return msr
        raise AssertionError("condition not reached within the timeout")

    def run_for(self, seconds):
        deadline = time.monotonic() + seconds
        msrs = []
        while time.monotonic() < deadline:
            msrs.append(self.answer_one())
        return msrs

    def close(self):
        self.sock.close()


@pytest.fixture
def remote():
    r = MiniRemote()
    yield r
    r.close()


def start_emulator(remote, **kw):
    kw.setdefault("krc", tolerant_krc())
    config = EmulatorConfig(remote=remote.address, control_port=0, **kw)
    return EmulatorProcess(config, start_method="fork").start()


@pytest.fixture
def emulator(remote):
    emu = start_emulator(remote)
    yield emu
    emu.stop()


@pytest.fixture
def control(emulator):
    with EmulatorControl(port=emulator.control_address[1]) as c:
        yield c


def requesting_start(msr, cmd):
    HS.request_start(cmd)


def in_cmd(msr):
    return msr["state"] == FriState.CMD


def test_measurements_are_well_formed_and_paced_at_the_cycle(remote, emulator):
    t0 = time.monotonic()
    msrs = [remote.answer_one() for _ in range(300)]
    elapsed = time.monotonic() - t0
    seqs = np.array([int(m["send_seq"]) for m in msrs])
    assert np.all(np.diff(seqs) == 1)
    stamps = np.array([float(m["timestamp"]) for m in msrs])
    np.testing.assert_allclose(np.diff(stamps), 0.001, atol=1e-5)
    # 300 cycles of 1 ms on the wall clock: never faster, and slower only by
    # the resynchronisations a loaded 2-core machine forces
    assert 0.27 <= elapsed <= 0.9
    # from the second on, each measurement reflects one of the remote's recent
    # commands (a few cycles behind at most when a busy host delays answers)
    refl = [int(m["refl_seq"]) for m in msrs[10:]]
    assert all(r in range(1, remote.seq + 1) for r in refl) and refl[-1] >= remote.seq - 5
    last = msrs[-1]
    assert last["state"] == FriState.MON and last["power"] != 0
    assert last["quality"] >= FriQuality.OK and last["answer_rate"] > 0.85
    assert 0.0 < last["latency"] < 1e-3


def test_handshake_moves_to_cmd_and_back(remote, emulator):
    remote.edit = requesting_start
    msr = remote.run_until(in_cmd)
    assert HS.acknowledged(msr) and msr["error"] == 0
    remote.edit = lambda msr, cmd: HS.request_stop(cmd)
    msr = remote.run_until(lambda m: m["state"] == FriState.MON)
    assert not HS.acknowledged(msr)


def test_injected_loss_forces_mon(remote, emulator, control):
    remote.edit = requesting_start
    remote.run_until(in_cmd)
    control.set_fault("cmd", loss_pct=40, seed=3)
    msr = remote.run_until(lambda m: m["state"] == FriState.MON, timeout_s=2.0)
    assert msr["error"] & KrcError.QUALITY_FALLBACK
    assert msr["quality"] < FriQuality.OK
    assert control.stats()["cmd_faults"]["dropped"] > 0
    control.set_fault("cmd")  # no faults: the link recovers and CMD comes back
    remote.run_until(in_cmd, timeout_s=3.0)


def test_start_refused_when_the_remote_does_not_mirror(remote, emulator):
    def off_pose(msr, cmd):
        HS.request_start(cmd)
        cmd["jnt_pos"][0] += 0.01

    remote.edit = off_pose
    msr = remote.run_until(lambda m: m["error"] & KrcError.INTERPOLATION)
    msrs = remote.run_for(0.2)
    assert all(m["state"] == FriState.MON for m in msrs)


def test_malformed_datagrams_are_dropped_and_counted(remote, emulator, control):
    remote.run_for(0.05)
    junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    bad_id = new_command()
    bad_id["datagram_id"] = 0x2006
    for data in (b"x", b"\x00" * 375, encode(bad_id), b"\x00" * 2000):
        junk.sendto(data, emulator.fri_address)
    junk.close()
    remote.run_for(0.1)
    stats = control.stats()
    assert stats["krc"]["malformed"] == 4
    assert remote.answer_one()["send_seq"] >= 0  # still streaming


def test_control_push_changes_the_emulated_state(remote, emulator, control):
    remote.run_for(0.05)
    truth = control.truth()
    assert len(truth["q_rad"]) == 7 and np.shape(truth["tcp_pose"]) == (4, 4)
    assert set(truth) >= {"contact_normal_force_n", "sensor_wrench", "state", "quality"}
    control.push("handle", force_n=[0.0, 0.0, -30.0])
    msrs = remote.run_for(0.15)
    ext_force = np.linalg.norm(msrs[-1]["est_ext_tcp_ft"][:3])
    assert ext_force == pytest.approx(30.0, rel=0.15)
    control.clear_push()
    msrs = remote.run_for(0.15)
    assert np.linalg.norm(msrs[-1]["est_ext_tcp_ft"][:3]) < 3.0


def test_control_drive_power_off_forces_mon(remote, emulator, control):
    remote.edit = requesting_start
    remote.run_until(in_cmd)
    control.set_power(False)
    msr = remote.run_until(lambda m: m["state"] == FriState.MON, timeout_s=1.0)
    assert msr["power"] == 0 and msr["error"] & KrcError.POWER_FALLBACK


def test_control_rejects_bad_requests(remote, emulator, control):
    with pytest.raises(EmulatorControlError, match="loss_pct"):
        control.set_fault("both", loss_pct=300)
    with pytest.raises(EmulatorControlError, match="unknown op"):
        control.call("fly")
    with pytest.raises(EmulatorControlError, match="force_n"):
        control.call("push", site="handle", force_n=[1, 2])
    remote.run_for(0.02)  # the emulator keeps running


def lockstep_run(remote, seconds: float, **kw):
    """(emulator seconds, wall seconds, measurements) of ``seconds`` answered by ``remote``; asserts
    that no cycle was skipped."""
    emu = start_emulator(remote, lockstep=True, **kw)
    try:
        remote.run_for(0.1)
        first = remote.answer_one()
        t0 = time.monotonic()
        msrs = remote.run_for(seconds)
        wall = time.monotonic() - t0
    finally:
        emu.stop()
    assert np.all(np.diff([int(m["send_seq"]) for m in msrs]) % 65536 == 1)
    return float(msrs[-1]["timestamp"]) - float(first["timestamp"]), wall, msrs


@pytest.mark.slow  # a timed figure: bench_emulator measures it in make bench; this runs in make soak
def test_lockstep_runs_faster_than_real_time(remote):
    sim, wall, _ = lockstep_run(remote, 1.0)
    assert sim / wall > 1.5


def test_paced_lockstep_never_runs_ahead_of_the_wall_clock_and_loses_no_cycle(remote):
    sim, wall, msrs = lockstep_run(remote, 0.5, lockstep_paced=True)
    assert sim <= wall + 0.002  # one cycle of catching up at most, and the one answered before t0
    assert len(msrs) > 20  # still running (a loaded host slows it; pacing never bunches it)


def test_pacing_is_refused_without_lockstep():
    with pytest.raises(EmulatorError, match="set lockstep too"):
        EmulatorConfig(lockstep_paced=True)


def test_lockstep_waits_for_the_answer_however_long_it_takes(remote):
    """Emulator time stands still until the measurement is answered: no timeout, no miss, no step."""
    emu = start_emulator(remote, lockstep=True)
    try:
        remote.answer_one()
        first = decode_measurement(remote.sock.recv(4096))  # not answered
        remote.sock.settimeout(0.3)
        with pytest.raises(socket.timeout):
            remote.sock.recv(4096)  # nothing new while we think
        remote.sock.settimeout(2.0)
        with EmulatorControl(port=emu.control_address[1]) as control:
            # pipelined like the real-time cycle: the next step already ran (with the previous
            # command), and nothing more until the answer comes
            assert control.truth()["sim_time_s"] == pytest.approx(float(first["timestamp"]) + 0.001, abs=1e-6)
        remote.sock.sendto(remote.answer(first), emu.fri_address)
        nxt = remote.answer_one()
        assert int(nxt["send_seq"]) == next_seq(int(first["send_seq"]))
        assert float(nxt["timestamp"]) == pytest.approx(float(first["timestamp"]) + 0.001, abs=1e-6)
    finally:
        emu.stop()
    assert emu.final_stats["lockstep_timeouts"] == 0 and emu.final_stats["link"]["miss_counter"] == 0


def test_lockstep_serves_a_request_after_the_answer_it_names_whichever_socket_came_first(remote):
    """A link holding the clock answers measurement k, then its appliance asks the control channel
    (after_seq=k). Answer and request travel on different sockets, so the request may be read
    first; it is then held until the answer is in and served at the same point of the cycle as
    one that came after the answer: the state one cycle past measurement k+1."""
    emu = start_emulator(remote, lockstep=True)
    served_at = {}
    try:
        for overtakes in (True, False, True):
            msr = decode_measurement(remote.sock.recv(4096))  # measurement k, not answered yet
            k, t_k = int(msr["send_seq"]), float(msr["timestamp"])
            control = EmulatorControl(port=emu.control_address[1], timeout_s=5.0, after_seq=lambda: k)
            reply = {}
            asking = threading.Thread(target=lambda: reply.update(control.truth()))
            if overtakes:
                asking.start()
                asking.join(0.3)
                assert asking.is_alive()  # held: its answer has not come yet
                remote.sock.sendto(remote.answer(msr), emu.fri_address)
            else:
                remote.sock.sendto(remote.answer(msr), emu.fri_address)
                asking.start()
            asking.join(5.0)
            control.close()
            served_at.setdefault(overtakes, []).append(round(reply["sim_time_s"] - t_k, 6))
            remote.answer_one()  # measurement k+1 (the emulator waits for it while we look)
    finally:
        emu.stop()
    assert served_at[True] == [0.002, 0.002] and served_at[False] == [0.002]


def test_lockstep_sends_again_a_measurement_nobody_received():
    """Before the remote listens (ICMP port unreachable) the first measurement is repeated, still cycle 0."""
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()  # nobody listens on the port yet
    config = EmulatorConfig(remote=("127.0.0.1", port), control_port=0, lockstep=True, krc=tolerant_krc())
    emu = EmulatorProcess(config, start_method="fork").start()
    try:
        time.sleep(0.3)
        late = MiniRemote(port=port)
        first = late.answer_one()
        second = late.answer_one()
        assert int(second["send_seq"]) == next_seq(int(first["send_seq"]))
        late.sock.close()
    finally:
        emu.stop()
    assert emu.final_stats["cycles"] <= 4  # the emulator did not run on while nobody listened


def test_lockstep_probes_again_when_a_remote_took_a_measurement_and_went():
    """A remote that received measurement k and closed without answering leaves no ICMP report:
    the emulator sends k again after LOCKSTEP_PROBE_S, so the next remote on the port starts at k
    (the lab's next `appliance` run against a lockstep black box)."""
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()  # bound after the fork, so the emulator holds no copy of the remote's socket
    config = EmulatorConfig(remote=("127.0.0.1", port), control_port=0, lockstep=True, krc=tolerant_krc())
    emu = EmulatorProcess(config, start_method="fork").start()
    try:
        first_remote = MiniRemote(port=port)
        for _ in range(5):
            first_remote.answer_one()
        taken = decode_measurement(first_remote.sock.recv(4096))  # taken, never answered
        first_remote.close()
        second = MiniRemote(port=port)
        t0 = time.monotonic()
        resumed = second.answer_one()
        waited_s = time.monotonic() - t0
        following = second.answer_one()
        second.close()
    finally:
        emu.stop()
    assert int(resumed["send_seq"]) == int(taken["send_seq"])  # the same cycle, sent again
    assert float(resumed["timestamp"]) == float(taken["timestamp"])
    assert int(following["send_seq"]) == next_seq(int(taken["send_seq"]))
    assert waited_s < 2 * LOCKSTEP_PROBE_S + 0.5
    assert emu.final_stats["lockstep_probes"] >= 1 and emu.final_stats["lockstep_timeouts"] == 0


def test_lockstep_with_fault_injection_carries_on_after_a_lost_answer(remote):
    emu = start_emulator(remote, lockstep=True, lockstep_timeout_s=0.01,
                         msr_faults=FaultConfig(delay_ms=0.1))
    try:
        remote.answer_one()
        data = remote.sock.recv(4096)  # not answered: a lossy path must not stall the emulator
        t0 = time.monotonic()
        nxt = decode_measurement(remote.sock.recv(4096))
        assert time.monotonic() - t0 < 0.5
        assert int(nxt["send_seq"]) == next_seq(int(decode_measurement(data)["send_seq"]))
    finally:
        emu.stop()
    assert emu.final_stats["lockstep_timeouts"] >= 1


def test_teach_push_moves_the_arm_and_it_stays(remote, emulator, control):
    """Cartesian impedance with zero stiffness (gravity compensation) over the wire."""

    def teach(msr, cmd):
        HS.set_strategy(cmd, 20)
        HS.request_start(cmd)
        cmd["cmd_flags"] = int(FLAGS_FOR_CONTROL[ControlMode.CART_IMP])
        cmd["cart_stiffness"] = 0.0
        cmd["cart_damping"] = 0.7
        cmd["add_tcp_ft"] = 0.0

    remote.edit = teach
    remote.run_until(lambda m: in_cmd(m) and m["control"] == ControlMode.CART_IMP)
    remote.run_for(0.1)
    start = np.array(control.truth()["tcp_pose"])[:3, 3]
    control.push("handle", force_n=[15.0, 0.0, 0.0])
    remote.run_for(0.3)
    control.clear_push()
    remote.run_for(0.4)
    left = np.array(control.truth()["tcp_pose"])[:3, 3]
    remote.run_for(0.3)
    later = np.array(control.truth()["tcp_pose"])[:3, 3]
    assert left[0] - start[0] > 0.01  # pushed along +x by more than a centimetre
    assert np.linalg.norm(later - left) < 0.2 * np.linalg.norm(left - start)


@pytest.mark.parametrize("command", [["-m", "sim.emulator"], ["-m", "appliance", "emulator"]])
def test_command_line_streams_and_exits_cleanly(remote, command):
    import subprocess
    import sys

    proc = subprocess.Popen(
        [sys.executable, *command, "--remote", f"127.0.0.1:{remote.address[1]}", "--control-port", "0",
         "--ft-port", "0", "--duration", "1.0", "--scene", "bare"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        # A cold interpreter importing MuJoCo and SciPy takes seconds on a busy host.
        remote.sock.settimeout(30.0)
        remote.answer_one()
        remote.sock.settimeout(2.0)
        msrs = remote.run_for(0.3)
    finally:
        out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert len(msrs) > 100
    assert "sending to 127.0.0.1:" in out and "cycles" in out


def test_command_line_refuses_bad_options_in_one_line():
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "sim.emulator", "--cycle-ms", "1.5"], capture_output=True, text=True, timeout=20)
    assert proc.returncode == 2
    assert proc.stderr.strip() == "emulator: FRI cycle 1.5 ms is not a whole number of 1 ms physics steps"
