"""The data path's must-show runs: 30 s of emulated teaching recorded at 1 kHz,
and a kill -9 in the middle of a recording, over the real FRI/CAN path."""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from appliance.service import Appliance
from recorder.reader import load_episode


@pytest.mark.parametrize("seconds", [pytest.param(30, marks=pytest.mark.slow), 6])
def test_emulated_teaching_at_1_khz_every_cycle_every_channel(tmp_path, free_ports_config, seconds):
    """``seconds`` of teaching (controller time), recorded without a lost cycle; the 30 s run
    (the original figure) is in ``make soak``, the default suite records 6 s."""
    cycles = seconds * 1000
    with Appliance(free_ports_config, tmp_path, lockstep=True) as app:
        app.set_mode("hold")
        app.wait_connected(30)
        app.tare()
        app.set_mode("teach")
        control = app.emulator_control()
        app.start_recording(f"{seconds} seconds", "planing", "A", metadata={"operator": "test"})
        start_cycle = app.client.status().cycles
        pushes = [[0, 12, 0], [0, -12, 0], [8, 0, 0], [-8, 0, 0]]
        i = 0
        while app.client.status().cycles - start_cycle < cycles:
            control.push("handle", pushes[i % 4], [0, 0, 0])
            i += 1
            time.sleep(0.5)
        control.clear_push()
        info = app.stop_recording()
    ep = load_episode(info.path)
    assert len(ep.cycle) >= cycles
    assert np.all(np.diff(ep.cycle) == 1), "cycles missing"
    sim_duration = (ep.cycle[-1] - ep.cycle[0] + 1) * 0.001
    assert sim_duration >= seconds
    assert np.ptp(ep.position_m, axis=0).max() > 0.02  # the pushes moved the arm
    assert ep.metadata["episode"]["operator"] == "test" and ep.metadata["episode"]["board"] == "A"
    with open(info.path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        topics = {c.topic for c in reader.get_summary().channels.values()}
        decoded = 0
        for _schema, channel, _msg, ros_msg in reader.iter_decoded_messages(topics=["/robot/joint_states"]):
            assert len(ros_msg.position) == 7
            decoded += 1
    assert decoded == len(ep.cycle)
    expected = {
        "/robot/joint_states", "/robot/tcp_pose/measured", "/robot/tcp_pose/commanded", "/robot/tcp_pose/setpoint",
        "/robot/wrench/krc_estimate", "/ft/wrench/raw", "/ft/wrench/compensated_sensor", "/ft/wrench/compensated_base",
        "/robot/wrench/setpoint", "/link/cycles", "/events",
    }
    assert expected <= topics


def test_kill_9_mid_recording_loses_at_most_0_2_s(tmp_path, free_ports_config, free_ports_toml):
    proc = subprocess.Popen(
        [sys.executable, "-m", "appliance", "--config", str(free_ports_toml), "--data-dir", str(tmp_path), "record", "--duration", "60"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    recordings = tmp_path / "recordings"
    deadline = time.monotonic() + 60
    while not (recordings.exists() and any(recordings.glob("*.mcap"))):
        assert proc.poll() is None, proc.stderr.read()
        assert time.monotonic() < deadline, "no recording started"
        time.sleep(0.1)
    time.sleep(3.0)
    killed_at_unix_s = time.time()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(10)
    time.sleep(1.0)  # its link and emulator children end with it (PR_SET_PDEATHSIG)
    with Appliance(free_ports_config, tmp_path, lockstep=True) as app:
        assert len(app.recovered) == 1
        rows = app.store.list_episodes()
    assert rows[0].status == "recovered"
    ep = load_episode(rows[0].path)
    assert np.all(np.diff(ep.cycle) == 1)
    assert ep.t_s[-1] > 2.0
    with open(rows[0].path, "rb") as f:
        last_log_ns = max(m.log_time for _s, _c, m in make_reader(f).iter_messages(topics=["/robot/joint_states"]))
    lost_s = killed_at_unix_s - last_log_ns * 1e-9
    assert lost_s <= 0.2, f"lost {lost_s:.3f} s of samples at the kill"
