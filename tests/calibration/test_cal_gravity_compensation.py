import dataclasses

import numpy as np
import pytest

from calibration.errors import CalibrationError
from calibration.frames import WristFrames, make_transform, transform_wrench
from calibration.gravity_compensation import GravityCompensator
from calibration.tare import average_window
from calibration.poses import suggested_orientations
from calibration.tool_load import STANDARD_GRAVITY_MPS2, bias_only_load, fit_tool_load

def _frames(wrist):
    return WristFrames(T_flange_sensor=wrist.T_FLANGE_SENSOR, T_sensor_tool=wrist.T_SENSOR_TOOL)


def _calibrated(wrist, rng):
    poses = np.array([o.rotation_base_sensor for o in suggested_orientations(wrist.random_rotations(1, rng)[0])])
    wrenches = np.array([average_window(wrist.noisy_samples(R, 300, rng)).mean for R in poses])
    return GravityCompensator(fit_tool_load(poses, wrenches), _frames(wrist))


def _flange_pose(R_base_flange, rng):
    return make_transform(R_base_flange, rng.uniform(-0.6, 0.6, 3))


def test_free_tool_is_compensated_over_an_orientation_sweep(wrist):
    rng = np.random.default_rng(8)
    compensator = _calibrated(wrist, rng)
    worst_force = worst_torque = 0.0
    for R_bf in wrist.random_rotations(300, rng):
        T_bf = _flange_pose(R_bf, rng)
        R_bs = _frames(wrist).base_sensor(T_bf)[:3, :3]
        raw = wrist.noisy_samples(R_bs, 1, rng)[0]  # a single, unfiltered sample
        contact = compensator.contact_wrenches(raw, T_bf).sensor
        worst_force = max(worst_force, np.linalg.norm(contact[:3]))
        worst_torque = max(worst_torque, np.linalg.norm(contact[3:]))
    print(f"\ncompensation sweep, 300 orientations, raw samples: worst |f| {worst_force:.3f} N, |t| {worst_torque:.4f} N*m")
    assert worst_force < 0.5
    assert worst_torque < 0.05


def test_contact_at_the_tool_is_reported_in_every_frame(wrist):
    rng = np.random.default_rng(9)
    poses = wrist.random_rotations(6, rng)
    compensator = GravityCompensator(fit_tool_load(poses, np.array([wrist.true_wrench(R) for R in poses])), _frames(wrist))
    T_bf = _flange_pose(wrist.random_rotations(1, rng)[0], rng)
    T_bs = _frames(wrist).base_sensor(T_bf)
    T_bt = _frames(wrist).base_tool(T_bf)
    contact_tool = np.array([4.0, -1.0, 25.0, 0.3, -0.2, 0.1])
    raw = wrist.true_wrench(T_bs[:3, :3]) + transform_wrench(contact_tool, wrist.T_SENSOR_TOOL)
    result = compensator.contact_wrenches(raw, T_bf)
    np.testing.assert_allclose(result.tool, contact_tool, atol=1e-9)
    np.testing.assert_allclose(result.sensor, transform_wrench(contact_tool, wrist.T_SENSOR_TOOL), atol=1e-9)
    np.testing.assert_allclose(result.base, transform_wrench(contact_tool, T_bt), atol=1e-9)
    at_tool = make_transform(T_bt[:3, :3], np.zeros(3))
    np.testing.assert_allclose(result.base_at_tool, transform_wrench(contact_tool, at_tool), atol=1e-9)


def test_pure_downward_push_in_base_frame(wrist):
    # Tool hanging straight down under a level flange: a 20 N push up from the
    # table on the tool tip reads +20 N along base z, no torque about the tip.
    frames = WristFrames(T_flange_sensor=np.eye(4), T_sensor_tool=make_transform(np.eye(3), [0, 0, 0.1]))
    rng = np.random.default_rng(1)
    poses = wrist.random_rotations(6, rng)
    compensator = GravityCompensator(fit_tool_load(poses, np.array([wrist.true_wrench(R) for R in poses])), frames)
    R_flip = np.diag([1.0, -1.0, -1.0])  # flange z pointing down
    T_bf = make_transform(R_flip, [0.5, 0.0, 0.4])
    push_sensor = np.array([0, 0, -20.0, 0, 0, 0])  # +z base is -z sensor; at the sensor origin line
    result = compensator.contact_wrenches(wrist.true_wrench(R_flip) + push_sensor, T_bf)
    np.testing.assert_allclose(result.base_at_tool, [0, 0, 20, 0, 0, 0], atol=1e-9)
    # About the base origin the push at (0.5, 0, 0.4) gives p x f = (0, -10, 0) N*m.
    np.testing.assert_allclose(result.base, [0, 0, 20, 0, -10, 0], atol=1e-9)


def test_bad_shapes_are_refused(wrist):
    rng = np.random.default_rng(1)
    poses = wrist.random_rotations(6, rng)
    compensator = GravityCompensator(fit_tool_load(poses, np.array([wrist.true_wrench(R) for R in poses])), _frames(wrist))
    with pytest.raises(CalibrationError, match="6-element wrench"):
        compensator.contact_wrench_sensor(np.zeros(3), np.eye(3))
    with pytest.raises(CalibrationError, match="4x4"):
        compensator.contact_wrenches(np.zeros(6), np.eye(3))


def _rot_x(a):
    return np.array([[1.0, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


def test_batch_compensation_closed_form():
    # Sensor z pointing down (flange rotated pi about x), a 2 kg tool 0.1 m below the sensor origin on its z axis.
    load = dataclasses.replace(bias_only_load(np.zeros(6)), mass_kg=2.0, com_sensor_m=np.array([0.0, 0.0, 0.1]))
    identity = WristFrames(T_flange_sensor=np.eye(4), T_sensor_tool=np.eye(4))
    compensator = GravityCompensator(load, identity)
    weight = 2.0 * STANDARD_GRAVITY_MPS2
    measured = np.array([[1.0, 0.0, weight, 0.0, 0.0, 0.0]])  # gravity along sensor +z, plus 1 N of contact along x
    sensor, base = compensator.contact_wrench_batch(measured, _rot_x(np.pi)[None])
    np.testing.assert_allclose(sensor, [[1.0, 0, 0, 0, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(base, [[1.0, 0, 0, 0, 0, 0]], atol=1e-12)  # x stays x under a rotation about x
    # Tilted 90 deg about x: the weight has a lever arm and makes a torque about sensor x.
    R_tilt = _rot_x(np.pi / 2)
    g_sensor = R_tilt.T @ np.array([0, 0, -weight])
    sensor, base = compensator.contact_wrench_batch(np.concatenate((g_sensor, np.cross([0, 0, 0.1], g_sensor)))[None], R_tilt[None])
    np.testing.assert_allclose(sensor, np.zeros((1, 6)), atol=1e-12)
    np.testing.assert_allclose(base, np.zeros((1, 6)), atol=1e-12)


def test_batch_equals_the_per_sample_form(wrist):
    rng = np.random.default_rng(4)
    compensator = _calibrated(wrist, rng)
    R_bf = wrist.random_rotations(50, rng)
    raw = np.stack([wrist.noisy_samples(_frames(wrist).base_sensor(make_transform(R, np.zeros(3)))[:3, :3], 1, rng)[0]
                    for R in R_bf]) + rng.normal(0, 5.0, (50, 6))
    sensor, base = compensator.contact_wrench_batch(raw, R_bf)
    for k in range(50):
        one = compensator.contact_wrenches(raw[k], make_transform(R_bf[k], np.zeros(3)))
        np.testing.assert_allclose(sensor[k], one.sensor, atol=1e-12)
        R_bs = R_bf[k] @ wrist.T_FLANGE_SENSOR[:3, :3]
        np.testing.assert_allclose(base[k], np.concatenate((R_bs @ one.sensor[:3], R_bs @ one.sensor[3:])), atol=1e-12)


def test_bias_only_load_removes_the_tare_and_rotates_to_base():
    compensator = GravityCompensator(bias_only_load([0.5, 0, 0, 0, 0, 0.1]), WristFrames(T_flange_sensor=np.eye(4), T_sensor_tool=np.eye(4)))
    w = np.array([[1.5, 2.0, 3.0, 0.1, 0.2, 0.4]])
    R_z90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    sensor, base = compensator.contact_wrench_batch(w, R_z90[None])
    np.testing.assert_allclose(sensor, [[1.0, 2.0, 3.0, 0.1, 0.2, 0.3]], atol=1e-12)
    np.testing.assert_allclose(base, [[-2.0, 1.0, 3.0, -0.2, 0.1, 0.3]], atol=1e-12)
    assert compensator.describe()["kind"] == "bias_only"
    with pytest.raises(CalibrationError, match="6 finite"):
        bias_only_load([1.0, 2.0])
