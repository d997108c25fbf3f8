"""The link in its own process, driven through LinkClient over shared memory,
against the fake KRC over loopback UDP."""
import os
import threading
import time

import numpy as np
import pytest

from drivers.fri.client import LinkCommandError
from drivers.fri.codec import FriState
from drivers.fri.link import LinkConfig, LinkError, TrajectoryState
from drivers.fri.process import LinkProcess
from drivers.fri.safety import SafetyLimits, TrajectoryRejected
from drivers.types import LinkMode
from tests.support.fri_fake_krc import FakeKrc, frame, trajectory


class PacedKrc(threading.Thread):
    """The fake KRC on a 1 ms wall clock in a thread."""

    def __init__(self, address):
        super().__init__(daemon=True)
        self.krc = FakeKrc(address, timeout_s=0.05)
        self.stop_event = threading.Event()
        self.answers = 0
        self.missing = 0

    def run(self):
        next_t = time.monotonic()
        while not self.stop_event.is_set():
            self.krc.send()
            if self.krc.try_receive(0.05) is None:
                self.missing += 1
            else:
                self.answers += 1
            next_t += 0.001
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                next_t = time.monotonic()

    def stop(self):
        self.stop_event.set()
        self.join(2.0)
        self.krc.close()


@pytest.fixture(scope="module")
def link_process():
    # the fake KRC is a Python thread of this process: on a loaded host it can miss 100 ms (the
    # default link-loss timeout) and the link rightly aborts the trajectory; a second is tolerated
    config = LinkConfig(listen_port=0, limits=SafetyLimits(watchdog_timeout_s=0.05, link_loss_timeout_s=1.0))
    with LinkProcess(config, sample_capacity=1 << 14, setpoint_capacity=1 << 10) as proc:
        krc = PacedKrc(proc.address)
        krc.start()
        yield proc, krc
        krc.stop()


def test_process_reports_scheduling_and_answers(link_process):
    proc, krc = link_process
    client = proc.client()
    st = client.wait_until(lambda s: s.cycles > 50, 5.0, "50 cycles")
    assert st.running and st.pid == proc.pid and st.port == proc.address[1]
    assert st.rt_priority == 80 and isinstance(st.rt_granted, bool)
    assert st.cpu_affinity
    assert st.stats["cycles"] >= 50 and st.stats["dropped_datagrams"] == 0
    assert krc.answers >= 50


def test_client_drives_modes_and_streams_a_trajectory(link_process):
    proc, krc = link_process
    client = proc.client()
    reader = client.samples()
    client.set_mode(LinkMode.HOLD)
    client.wait_commanding(5.0)
    # longer than the 1024-point ring: the client's feeder tops it up
    n = 1500
    frames = [frame(x=0.5 + 0.03 * (1 - np.cos(np.pi * i / (n - 1))) / 2) for i in range(n)]
    points = trajectory(frames, tcp_ft=(0, 0, -20, 0, 0, 0), stiffness=(4000, 4000, 0, 200, 200, 200))
    trajectory_id = client.execute(points)
    st = client.wait_until(lambda s: s.trajectory_state != TrajectoryState.RUNNING, 10.0, "the trajectory to end")
    assert st.trajectory_state == TrajectoryState.DONE and st.mode == LinkMode.HOLD
    samples = reader.read()
    assert reader.lost == 0
    np.testing.assert_array_equal(np.diff(samples["cycle"].astype(int)), 1)  # no cycle missing
    ex = samples[samples["trajectory_id"] == trajectory_id]
    assert ex["trajectory_index"].max() == n - 1
    assert np.all(np.diff(ex["trajectory_index"].astype(int)) >= 0)
    np.testing.assert_allclose(ex["setpoint_tcp_ft"][:, 2], -20)
    assert ex["setpoint_cart_pos"][-1, 3] == pytest.approx(0.53, abs=1e-5)


def test_execute_checks_before_sending(link_process):
    proc, krc = link_process
    client = proc.client()
    client.set_mode(LinkMode.HOLD)
    client.wait_commanding(5.0)
    before = proc._setpoints.write_count
    here = client.status().msr_cart_pos
    bad = trajectory([here] * 10, tcp_ft=(0, 0, -150, 0, 0, 0))
    with pytest.raises(TrajectoryRejected, match="max force"):
        client.execute(bad)
    far = trajectory([frame(x=0.2)] * 10)
    with pytest.raises(TrajectoryRejected, match="start offset"):
        client.execute(far)
    assert proc._setpoints.write_count == before


def test_estop_and_reset_through_the_client(link_process):
    proc, krc = link_process
    client = proc.client()
    client.set_mode(LinkMode.HOLD)
    client.wait_commanding(5.0)
    client.estop()
    assert client.status().mode == LinkMode.STOPPED
    with pytest.raises(LinkCommandError, match="e-stop is latched"):
        client.set_mode(LinkMode.TEACH)
    client.reset()
    assert client.status().mode == LinkMode.HOLD
    client.set_mode(LinkMode.MONITOR)
    st = client.wait_until(lambda s: s.fri_state == FriState.MON, 5.0, "MON")
    assert not st.commanding


def test_a_taken_port_is_a_clear_error(link_process):
    proc, _ = link_process
    with pytest.raises(LinkError, match="cannot bind"):
        LinkProcess(LinkConfig(listen_port=proc.address[1]), rt_priority=None).start()


def test_the_link_process_runs_without_a_math_thread_pool(monkeypatch):
    # make test exports OPENBLAS_NUM_THREADS=1; a user's shell does not
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        monkeypatch.delenv(name, raising=False)
    with LinkProcess(LinkConfig(listen_port=0), rt_priority=None) as proc:
        threads = os.listdir(f"/proc/{proc.pid}/task")
        assert len(threads) == 1, f"the link process has {len(threads)} threads"
    assert "OPENBLAS_NUM_THREADS" not in os.environ  # the parent's environment is left as it was


class _AckWatch:
    """The link loop's status record, noting the mode it shows when each control is acknowledged."""

    def __init__(self, record):
        self.record = record
        self.modes_at_ack = []

    def __getitem__(self, key):
        return self.record[key]

    def __setitem__(self, key, value):
        if key == "control_ack_seq":
            self.modes_at_ack.append(LinkMode(int(self.record["mode"])))
        self.record[key] = value


def test_a_control_is_acknowledged_only_once_the_status_shows_its_effect():
    # A client reads the status as soon as its control is acknowledged: after reset() the lab
    # runner asked the mode and found STOPPED still there ("the e-stop is latched") when the
    # link process was preempted between the acknowledgement and its status update.
    from drivers.fri.link import FriLink
    from drivers.fri.process import _LinkLoop
    from drivers.fri.shm_protocol import CONTROL_DTYPE, STATUS_DTYPE, ControlOp
    from drivers.ring import ShmRing

    status, control = ShmRing(STATUS_DTYPE, 1, create=True), ShmRing(CONTROL_DTYPE, 8, create=True)
    link = FriLink(LinkConfig(listen_port=0), stats_record=status.records[0]["stats"])
    try:
        loop = _LinkLoop(link, control, status)
        loop._update_status()
        watch = loop.status = _AckWatch(loop.status)
        for seq, op, mode in ((1, ControlOp.SET_MODE, LinkMode.HOLD), (2, ControlOp.ESTOP, 0), (3, ControlOp.RESET, 0)):
            rec = np.zeros((), CONTROL_DTYPE)
            rec["seq"], rec["op"], rec["mode"] = seq, op, mode
            control.push(rec)
            loop._apply_controls()
        assert watch.modes_at_ack == [LinkMode.HOLD, LinkMode.STOPPED, LinkMode.HOLD]
        assert int(status.records[0]["control_ack_seq"]) == 3
    finally:
        link.close()
        status.close()
        control.close()
