"""Kinesthetic recording end to end: appliance + emulator over FRI and socketcand."""
import subprocess
import sys
import time

import numpy as np
import pytest

from appliance.errors import UserError
from appliance.service import Appliance
from recorder.reader import load_episode


@pytest.fixture(scope="module")
def app(tmp_path_factory, free_ports_config):
    with Appliance(free_ports_config, tmp_path_factory.mktemp("data"), lockstep=True) as a:
        a.set_mode("hold")
        a.wait_connected(30)
        yield a


def test_a_pushed_teach_demonstration_is_recorded_with_every_cycle(app):
    bias = app.tare()
    assert np.linalg.norm(bias[:3]) > 1.0  # the plane's weight and the sensor offset
    app.set_mode("teach")
    control = app.emulator_control()
    start = control.truth()["tcp_pose"]
    episode_id = app.start_recording("pushed", "planing", "A")
    control.push("handle", [0.0, 15.0, 0.0], [0.0, 0.0, 0.0])
    time.sleep(1.0)
    control.clear_push()
    time.sleep(0.5)
    info = app.stop_recording()
    app.set_mode("hold")
    assert info.episode_id == episode_id and info.name == "pushed" and info.board == "A"
    ep = load_episode(info.path)
    assert np.all(np.diff(ep.cycle) == 1), "a cycle is missing from the recording"
    assert ep.ft_valid.mean() > 0.3
    moved = np.linalg.norm(ep.position_m[-1] - np.asarray(start)[:3, 3])
    assert moved > 0.01
    assert [e.episode_id for e in app.episodes()] == [episode_id]


def test_recording_twice_is_refused(app):
    app.start_recording("a")
    try:
        with pytest.raises(UserError, match="already running"):
            app.start_recording("b")
    finally:
        app.stop_recording()


def test_record_command_prints_the_episode_path(tmp_path, free_ports_toml):
    proc = subprocess.run(
        [sys.executable, "-m", "appliance", "--config", str(free_ports_toml), "--data-dir", str(tmp_path), "record", "--duration", "1"],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    path = proc.stdout.strip().splitlines()[-1]
    assert path.endswith(".mcap") and path.startswith(str(tmp_path))
    ep = load_episode(path)
    assert 0.7 < ep.t_s[-1] - ep.t_s[0] < 3.0


def test_record_without_duration_is_a_one_line_error(tmp_path, free_ports_toml):
    proc = subprocess.run(
        [sys.executable, "-m", "appliance", "--config", str(free_ports_toml), "--data-dir", str(tmp_path), "record"],
        capture_output=True, text=True, timeout=60,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and "--duration" in proc.stderr


def test_the_panel_hand_pushes_in_teach_mode_only(app):
    control = app.emulator_control()
    app.set_mode("hold")
    held = np.asarray(control.truth()["tcp_pose"])[:3, 3]
    with pytest.raises(UserError, match="teach mode only"):
        app.push_hand([0.0, 40.0, 0.0])
    time.sleep(0.3)
    assert np.linalg.norm(np.asarray(control.truth()["tcp_pose"])[:3, 3] - held) < 0.001  # nothing pushed it
    app.set_mode("teach")
    try:
        start = np.asarray(control.truth()["tcp_pose"])[:3, 3]
        pushed_at = app.client.latest_samples(1)[-1]["cycle"]
        app.push_hand([0.0, 15.0, 0.0])
        assert wait_for_cycles(app, pushed_at + 500)  # half a second of robot time
        app.push_hand([0.0, 0.0, 0.0])
        moved = np.asarray(control.truth()["tcp_pose"])[:3, 3] - start
        assert moved[1] > 0.005
    finally:
        app.set_mode("hold")


def test_the_panel_hand_at_its_full_push_guides_the_arm_slower_than_t1_and_keeps_it_turned_as_it_was(app):
    """The panel's 40 N for a second of robot time (a mouse held down on a loaded host): a bare
    force on the gravity-compensated arm ran it at metres per second and turned the plane
    (12 N for 1 s: 16 cm and 55 degrees), and the next demonstration's wrist then turned axis 7
    faster than an LWR can (dropped by the link as implausible: in lockstep a lost link)."""
    from appliance.emulation import HAND_DAMPING_N_S_M
    from drivers.fri.safety import LWR_JOINT_SPEED_RAD_S

    app.set_mode("teach")
    try:
        implausible = app.client.status().stats["implausible"]
        first = app.client.latest_samples(1)[-1]
        app.push_hand([40.0, 0.0, 0.0])
        assert wait_for_cycles(app, first["cycle"] + 1000)
        app.push_hand([0.0, 0.0, 0.0])
        assert wait_for_cycles(app, first["cycle"] + 1300)  # let go: the arm coasts out
        samples = app.client.latest_samples(1300)
        samples = samples[samples["cycle"] > first["cycle"]]
    finally:
        app.set_mode("hold")
    t = samples["krc_time_s"]
    p = samples["msr_cart_pos"][:, [3, 7, 11]]
    q = samples["msr_jnt_pos"]
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(t)
    assert np.ptp(p[:, 0]) > 0.05  # it was pushed along x
    assert speed.max() < 40.0 / HAND_DAMPING_N_S_M * 1.1 < 0.25, speed.max()  # T1: 250 mm/s
    joint_speed = np.abs(np.diff(q, axis=0)) / np.diff(t)[:, None]
    assert np.all(joint_speed.max(axis=0) < LWR_JOINT_SPEED_RAD_S), joint_speed.max(axis=0) / LWR_JOINT_SPEED_RAD_S
    frames = samples["msr_cart_pos"].reshape(-1, 3, 4)[:, :, :3]
    turned = np.degrees(np.arccos(np.clip((np.einsum("ij,nij->n", frames[0], frames) - 1.0) / 2.0, -1.0, 1.0)))
    assert turned.max() < 2.0, turned.max()
    assert app.client.status().stats["implausible"] == implausible


def wait_for_cycles(app, cycle: int, timeout_s: float = 120.0) -> bool:
    """Wait (wall clock) until the link has seen ``cycle``: a lockstep emulator on a loaded host
    runs slower than real time, so a push is timed in robot cycles, not seconds."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if app.client.latest_samples(1)[-1]["cycle"] >= cycle:
            return True
        time.sleep(0.01)
    return False
