"""Calibration in the emulator, over the real path: the appliance starts the
emulator (lockstep) and the link process; the arm moves over FRI 1.0 on
loopback UDP; the F/T samples come from the emulated ATI NETCANOEM device on
a python-can socketcand bus across processes, through the link's cycle ring.

The truth is the MuJoCo model's (sim/arm_physics.py): the mass below the
sensing origin and its centre of mass in the sensor frame.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest

from appliance.calibration_procedure import (
    CalibrationRefused,
    CalibrationSettings,
    GuidedMotion,
    calibration_dir,
    emulator_wrist_frames,
    run_calibration,
    static_window,
)
from appliance.config import Config
from appliance.errors import UserError
from appliance.motion import rotation_angle_deg
from appliance.service import Appliance
from calibration.gravity_compensation import GravityCompensator
from calibration.store import latest_calibration
from calibration.poses import cone_orientations
from drivers.fri.codec import frame_to_matrix
from sim.arm_physics import ArmPhysics

SCENE = "planing"
# Fewer, faster poses than the command's defaults keep the module near a minute.
# The 2-core CI host is shared: a starved emulator can make its KRC leave CMD
# (link-quality fallback); the procedure re-enters hold and retries the move.
SETTINGS = CalibrationSettings(poses=4, tilt_deg=40.0, samples=200, settle_s=0.3, speed_rad_s=1.0, speed_m_s=0.2,
                               link_retries=8)


@pytest.fixture(scope="module")
def truth():
    physics = ArmPhysics(SCENE)
    return physics.tool_mass_kg(), physics.tool_com_sensor_m()


@pytest.fixture(scope="module")
def frames():
    return emulator_wrist_frames(SCENE)


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    config = Config()
    config.robot.listen_port = 0
    config.emulator.control_port = 0
    config.emulator.scene = SCENE
    # Tolerate a starved emulator for 0.4 s (default 0.1 s) before declaring the link lost.
    config.limits = dataclasses.replace(config.limits, link_loss_timeout_s=0.4)
    with Appliance(config, tmp_path_factory.mktemp("appliance"), lockstep=True) as running:
        running.set_mode("hold")
        running.wait_connected(15.0)
        yield running


@pytest.fixture(scope="module")
def calibrated(app, frames):
    data_dir = app.data_dir  # the appliance's own: it reloads the newest file there
    start = frame_to_matrix(app.client.status().msr_cart_pos)
    events = []
    result = run_calibration(app, frames, data_dir, SETTINGS, progress=events.append)
    return result, data_dir, start, events


def _measured(app) -> np.ndarray:
    return frame_to_matrix(app.client.status().msr_cart_pos)


def test_recovers_the_mass_within_2_percent_and_the_centre_of_mass_within_3_mm(calibrated, truth):
    result, _, _, _ = calibrated
    mass_kg, com_m = truth
    load = result.tool_load
    mass_error = abs(load.mass_kg - mass_kg) / mass_kg
    com_error_m = float(np.linalg.norm(load.com_sensor_m - com_m))
    print(f"\ncalibration: mass {load.mass_kg:.4f} kg (true {mass_kg:.4f}, error {100 * mass_error:.3f} %), "
          f"centre of mass error {1000 * com_error_m:.3f} mm, residuals {load.force_residual_rms_n:.4f} N / "
          f"{load.torque_residual_rms_nm:.5f} N*m rms, condition {load.condition_number:.2f}")
    assert mass_error < 0.02
    assert com_error_m < 0.003
    assert load.pose_count == 5


def test_the_saved_file_is_the_newest_and_reads_back(app, calibrated, frames):
    result, data_dir, _, events = calibrated
    record = latest_calibration(calibration_dir(data_dir))
    assert record.path == result.record.path
    assert record.sensor_serial.startswith("FT")
    assert record.tool_load.mass_kg == pytest.approx(result.tool_load.mass_kg, rel=1e-12)
    assert np.allclose(record.frames.T_flange_sensor, frames.T_flange_sensor)
    assert events[-1].stage == "saved" and events[-1].message == str(record.path)
    assert app.calibration is not None and app.calibration.path == record.path  # in use at once


def test_the_arm_is_back_at_the_start_pose(app, calibrated):
    _, _, start, _ = calibrated
    now = _measured(app)
    assert np.linalg.norm(now[:3, 3] - start[:3, 3]) < 0.002
    assert rotation_angle_deg(now[:3, :3], start[:3, :3]) < 0.5


def test_compensated_free_tool_stays_below_half_a_newton_over_a_sweep(app, calibrated, frames):
    result, data_dir, start, _ = calibrated
    compensator = GravityCompensator(latest_calibration(calibration_dir(data_dir)).tool_load, frames)
    motion = GuidedMotion(app, SETTINGS)
    centre = start.copy()
    centre[2, 3] += SETTINGS.lift_m
    motion.move(centre, "the lifted start pose")
    R_msr_sensor = frames.T_flange_sensor[:3, :3]
    R_start_sensor = start[:3, :3] @ R_msr_sensor
    # Orientations the fit never saw: other tilts, azimuths between the fit's; then the start one.
    sweep = [o.rotation_base_sensor for o in cone_orientations(R_start_sensor, 25.0, 3)[:2]]
    sweep += [cone_orientations(R_start_sensor, 50.0, 3)[2].rotation_base_sensor, R_start_sensor]
    worst_force, worst_torque = 0.0, 0.0
    for i, R_base_sensor in enumerate(sweep):
        goal = centre.copy()
        goal[:3, :3] = frames.base_flange_for_sensor_rotation(R_base_sensor)
        motion.move(goal, f"sweep pose {i}")
        time.sleep(SETTINGS.settle_s)
        window = static_window(app.client, R_msr_sensor, 120, SETTINGS.timeout_s, SETTINGS.max_motion_deg,
                               SETTINGS.max_motion_m, f"sweep {i}")
        contact = np.array([
            compensator.contact_wrench_sensor(wrench, R)
            for wrench, R in zip(window.wrenches, window.rotations_base_sensor(R_msr_sensor))
        ])
        worst_force = max(worst_force, float(np.linalg.norm(contact[:, :3], axis=1).max()))
        worst_torque = max(worst_torque, float(np.linalg.norm(contact[:, 3:], axis=1).max()))
    print(f"\ncompensation over {len(sweep)} orientations x 120 samples (each, not averaged): "
          f"worst |f| {worst_force:.3f} N, worst |t| {worst_torque:.4f} N*m")
    assert worst_force < 0.5
    assert worst_torque < 0.05


def test_a_plan_too_narrow_to_identify_the_tool_is_refused_before_moving(app, frames, tmp_path):
    before = _measured(app)
    with pytest.raises(UserError, match="planned calibration poses cannot identify the tool.*distinct gravity"):
        run_calibration(app, frames, tmp_path, CalibrationSettings(tilt_deg=4.0, lift_m=0.0))
    assert np.linalg.norm(_measured(app)[:3, 3] - before[:3, 3]) < 0.002
    assert not calibration_dir(tmp_path).exists()


def test_a_push_on_the_tool_during_one_pose_is_refused_and_nothing_is_saved(app, calibrated, frames, tmp_path):
    _, _, start, _ = calibrated
    centre = start.copy()
    centre[2, 3] += SETTINGS.lift_m
    GuidedMotion(app, SETTINGS).move(centre, "the lifted start pose")  # clear of the board, lift_m=0 below
    control = app.emulator_control()

    def disturb(event) -> None:
        if event.stage == "measure" and event.label == "cone1" and "settling" in event.message:
            control.push("tcp", (0.0, 3.0, 0.0))  # N, world frame, below the sensor
        elif event.stage in ("move", "return", "fit"):
            control.clear_push()

    settings = dataclasses.replace(SETTINGS, poses=3, samples=100, settle_s=0.5, lift_m=0.0)
    try:
        with pytest.raises(CalibrationRefused, match=r"refused, not saved: force residual .* N rms exceeds 0.25 N") as info:
            run_calibration(app, frames, tmp_path, settings, progress=disturb)
    finally:
        control.clear_push()
    refusal = info.value
    worst = int(np.argmax(np.linalg.norm(refusal.tool_load.pose_residuals[:, :3], axis=1)))
    assert refusal.poses[worst].label == "cone1"
    assert not calibration_dir(tmp_path).exists()
    now = _measured(app)
    assert np.linalg.norm(now[:3, 3] - centre[:3, 3]) < 0.003
    assert rotation_angle_deg(now[:3, :3], centre[:3, :3]) < 1.0


def test_the_calibration_is_recorded_and_every_message_opens_in_rosbags(calibrated):
    from pathlib import Path

    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from recorder.reader import load_episode

    result, _, _, _ = calibrated
    recording = result.record.recording
    assert recording and latest_calibration(calibration_dir(calibrated[1])).recording == recording
    counts: dict[str, int] = {}
    with AnyReader([Path(recording)], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
    ep = load_episode(recording)
    assert counts["/link/cycles"] == len(ep) > 1000 and counts["/ft/wrench/filtered"] == int(ep.ft_valid.sum())
    assert ep.metadata["episode"]["kind"] == "calibration"
    end = ep.metadata["episode_end"]
    assert end["outcome"] == "saved" and end["calibration_id"] == result.record.calibration_id
