import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calibration.errors import CalibrationError, FitQualityError
from calibration.tare import average_window
from calibration.poses import suggested_orientations
from calibration.tool_load import (
    GRAVITY_BASE_MPS2,
    QualityLimits,
    check_known_mass,
    fit_quality_problems,
    fit_tool_load,
    gravity_in_sensor,
    pose_regressor,
    require_fit_quality,
)

SAMPLES_PER_POSE = 300


def _averaged(wrist, rotations, rng):
    return np.array([average_window(wrist.noisy_samples(R, SAMPLES_PER_POSE, rng)).mean for R in rotations])


def _six_axis_poses(wrist, rng):
    start = wrist.random_rotations(1, rng)[0]
    return np.array([o.rotation_base_sensor for o in suggested_orientations(start)])


def test_regressor_reproduces_the_model(wrist):
    g_s = np.array([1.0, -4.0, 8.0])
    x = np.r_[wrist.MASS_KG, wrist.MASS_KG * wrist.COM_SENSOR_M, wrist.FORCE_BIAS_N, wrist.TORQUE_BIAS_NM]
    expected = np.r_[wrist.FORCE_BIAS_N + wrist.MASS_KG * g_s, wrist.TORQUE_BIAS_NM + np.cross(wrist.COM_SENSOR_M, wrist.MASS_KG * g_s)]
    np.testing.assert_allclose(pose_regressor(g_s) @ x, expected, atol=1e-12)


def test_gravity_in_sensor_is_transpose_rotation():
    R = Rotation.from_euler("y", 90, degrees=True).as_matrix()  # sensor x points down
    np.testing.assert_allclose(gravity_in_sensor(R), [9.80665, 0, 0], atol=1e-12)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_six_axis_poses_with_mini45_noise_recover_mass_and_com(seed, wrist):
    rng = np.random.default_rng(seed)
    poses = _six_axis_poses(wrist, rng)
    load = fit_tool_load(poses, _averaged(wrist, poses, rng))
    assert abs(load.mass_kg - wrist.MASS_KG) / wrist.MASS_KG < 0.02
    assert np.linalg.norm(load.com_sensor_m - wrist.COM_SENSOR_M) < 0.003
    np.testing.assert_allclose(load.force_bias_n, wrist.FORCE_BIAS_N, atol=0.02)
    np.testing.assert_allclose(load.torque_bias_nm, wrist.TORQUE_BIAS_NM, atol=0.002)
    # Averaged noise is 0.05/sqrt(300) N: residuals at that level, well inside the limits.
    assert load.force_residual_rms_n < 0.01
    assert load.torque_residual_rms_nm < 0.001
    assert load.condition_number == pytest.approx(1.0, abs=1e-6)
    assert fit_quality_problems(load) == []


def test_noise_free_fit_is_exact_for_random_poses(wrist):
    rng = np.random.default_rng(7)
    poses = wrist.random_rotations(5, rng)
    load = fit_tool_load(poses, np.array([wrist.true_wrench(R) for R in poses]))
    assert load.mass_kg == pytest.approx(wrist.MASS_KG, rel=1e-10)
    np.testing.assert_allclose(load.com_sensor_m, wrist.COM_SENSOR_M, atol=1e-10)
    np.testing.assert_allclose(load.static_wrench(poses[2]), wrist.true_wrench(poses[2]), atol=1e-10)


def test_three_orthogonal_orientations_suffice(wrist):
    rng = np.random.default_rng(11)
    poses = _six_axis_poses(wrist, rng)[[0, 2, 4]]
    load = fit_tool_load(poses, _averaged(wrist, poses, rng))
    assert abs(load.mass_kg - wrist.MASS_KG) / wrist.MASS_KG < 0.02
    assert np.linalg.norm(load.com_sensor_m - wrist.COM_SENSOR_M) < 0.003


def test_fewer_than_three_orientations_are_refused(wrist):
    rng = np.random.default_rng(0)
    poses = wrist.random_rotations(2, rng)
    with pytest.raises(CalibrationError, match="at least 3 static orientations"):
        fit_tool_load(poses, _averaged(wrist, poses, rng))


def test_rotations_about_gravity_only_are_refused(wrist):
    # Turning the sensor about the vertical leaves g_s unchanged: one direction.
    tilt = Rotation.from_euler("x", 40, degrees=True)
    poses = np.array([(Rotation.from_euler("z", a, degrees=True) * tilt).as_matrix() for a in (0, 90, 180, 270)])
    with pytest.raises(CalibrationError, match="only 1 distinct gravity direction"):
        fit_tool_load(poses, _averaged(wrist, poses, np.random.default_rng(0)))


def test_near_parallel_gravity_directions_are_refused(wrist):
    rng = np.random.default_rng(5)
    poses = np.array([Rotation.from_rotvec(np.radians(3) * np.array([np.cos(a), np.sin(a), 0])).as_matrix()
                      for a in np.linspace(0, 2 * np.pi, 6, endpoint=False)])
    with pytest.raises(CalibrationError, match="distinct gravity direction"):
        fit_tool_load(poses, _averaged(wrist, poses, rng))


def test_narrow_cone_is_refused_by_conditioning(wrist):
    rng = np.random.default_rng(5)
    # 12 deg apart counts as distinct, but a 6 deg cone is badly conditioned.
    poses = np.array([Rotation.from_rotvec(np.radians(6) * np.array([np.cos(a), np.sin(a), 0])).as_matrix()
                      for a in np.linspace(0, 2 * np.pi, 6, endpoint=False)])
    with pytest.raises(CalibrationError, match="condition number"):
        fit_tool_load(poses, _averaged(wrist, poses, rng))


def test_mismatched_inputs_are_refused():
    with pytest.raises(CalibrationError, match="one wrench"):
        fit_tool_load(np.stack([np.eye(3)] * 3), np.zeros((2, 6)))
    with pytest.raises(CalibrationError, match="not proper rotation"):
        fit_tool_load(np.stack([np.eye(3), 2 * np.eye(3), np.eye(3)]), np.zeros((3, 6)))


def test_known_mass_sign_check(wrist):
    rng = np.random.default_rng(21)
    poses = _six_axis_poses(wrist, rng)
    good = fit_tool_load(poses, _averaged(wrist, poses, rng))
    check_known_mass(good, wrist.MASS_KG)
    # A sensor reporting the opposite sign fits a negative mass.
    inverted = fit_tool_load(poses, -_averaged(wrist, poses, rng))
    assert inverted.mass_kg == pytest.approx(-wrist.MASS_KG, rel=0.02)
    with pytest.raises(CalibrationError, match="wrong sign"):
        check_known_mass(inverted, wrist.MASS_KG)
    assert any("not positive" in p for p in fit_quality_problems(inverted))
    with pytest.raises(CalibrationError, match=r"differs from the known 2 kg by -25"):
        check_known_mass(good, 2.0)


def test_quality_check_flags_a_disturbed_pose(wrist):
    rng = np.random.default_rng(3)
    poses = _six_axis_poses(wrist, rng)
    wrenches = _averaged(wrist, poses, rng)
    wrenches[4, :3] += [0.0, 2.0, 0.0]  # a cable pulling 2 N at pose 4
    load = fit_tool_load(poses, wrenches)
    problems = fit_quality_problems(load)
    assert any(p.startswith("force residual") and "pose 4" in p for p in problems)
    with pytest.raises(FitQualityError, match="force residual"):
        require_fit_quality(load)
    require_fit_quality(load, QualityLimits(max_force_residual_rms_n=2.0, max_torque_residual_rms_nm=1.0))


def test_noise_figures_used_are_the_mini45_ones(wrist):
    rng = np.random.default_rng(0)
    samples = wrist.noisy_samples(np.eye(3), 20000, rng)
    np.testing.assert_allclose(samples.std(axis=0), wrist.MINI45_NOISE_STD, rtol=0.03)
