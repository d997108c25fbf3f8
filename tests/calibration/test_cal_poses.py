"""Planning the calibration's orientations and telling a still window (calibration.poses,
calibration.static_window)."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calibration.errors import CalibrationError
from calibration.poses import cone_orientations, plan_orientations, suggested_orientations
from calibration.static_window import measure_window
from calibration.tare import average_window
from calibration.tool_load import GRAVITY_BASE_MPS2, fit_tool_load, gravity_in_sensor
from drivers.fri.codec import matrix_to_frame
from drivers.types import CYCLE_SAMPLE_DTYPE

SAMPLES_PER_POSE = 300


def _averaged(wrist, rotations, rng):
    return np.array([average_window(wrist.noisy_samples(R, SAMPLES_PER_POSE, rng)).mean for R in rotations])


def test_suggested_orientations_put_gravity_on_each_sensor_axis():
    start = Rotation.from_euler("xyz", [20, -35, 170], degrees=True).as_matrix()
    orientations = suggested_orientations(start)
    assert [o.label for o in orientations] == ["+x", "-x", "+y", "-y", "+z", "-z"]
    g = np.linalg.norm(GRAVITY_BASE_MPS2)
    for o in orientations:
        np.testing.assert_allclose(o.rotation_base_sensor, start @ o.rotation_relative, atol=1e-12)
        np.testing.assert_allclose(gravity_in_sensor(o.rotation_base_sensor) / g, o.gravity_direction_sensor, atol=1e-12)
        np.testing.assert_allclose(o.rotation_relative.T @ o.rotation_relative, np.eye(3), atol=1e-12)
        assert np.linalg.det(o.rotation_relative) == pytest.approx(1.0)


def test_suggested_orientations_are_smallest_turns():
    # Sensor z up at the start: gravity along -z, so -z needs no turn, +z a half turn, the rest 90 deg.
    tilts = {o.label: o.tilt_deg for o in suggested_orientations(np.eye(3))}
    assert tilts == pytest.approx({"+x": 90, "-x": 90, "+y": 90, "-y": 90, "+z": 180, "-z": 0})


@pytest.mark.parametrize("tilt_deg", [30.0, 45.0])
def test_cone_orientations_stay_within_the_tilt_and_identify_the_tool(wrist, tilt_deg):
    rng = np.random.default_rng(13)
    start = wrist.random_rotations(1, rng)[0]
    orientations = cone_orientations(start, tilt_deg=tilt_deg, count=6)
    u0 = gravity_in_sensor(start) / np.linalg.norm(GRAVITY_BASE_MPS2)
    for o in orientations:
        g_unit = gravity_in_sensor(o.rotation_base_sensor) / np.linalg.norm(GRAVITY_BASE_MPS2)
        np.testing.assert_allclose(g_unit, o.gravity_direction_sensor, atol=1e-12)
        assert np.degrees(np.arccos(np.clip(g_unit @ u0, -1, 1))) == pytest.approx(tilt_deg)
    poses = np.array([o.rotation_base_sensor for o in orientations])
    load = fit_tool_load(poses, _averaged(wrist, poses, rng))
    assert abs(load.mass_kg - wrist.MASS_KG) / wrist.MASS_KG < 0.02
    assert np.linalg.norm(load.com_sensor_m - wrist.COM_SENSOR_M) < 0.003
    assert load.condition_number < (5.5 if tilt_deg == 30.0 else 3.5)


def test_cone_settings_are_checked():
    with pytest.raises(CalibrationError, match="tilt_deg"):
        cone_orientations(np.eye(3), tilt_deg=0.0)
    with pytest.raises(CalibrationError, match="count >= 3"):
        cone_orientations(np.eye(3), count=2)


def test_plan_refuses_a_set_that_cannot_identify_the_tool_before_anything_moves():
    start = Rotation.from_euler("x", 180, degrees=True).as_matrix()  # sensor z down
    planned = plan_orientations(start, "axes", tilt_deg=90.0)
    assert sorted(o.label for o in planned) == ["+x", "+y", "-x", "-y"]
    with pytest.raises(CalibrationError, match=r"cannot identify the tool \(1 orientations, pattern axes, tilt 45 deg\)"):
        plan_orientations(start, "axes", tilt_deg=45.0)
    with pytest.raises(CalibrationError, match="distinct gravity direction"):
        plan_orientations(start, "cone", tilt_deg=3.0, count=3)
    plan_orientations(start, "cone", tilt_deg=12.0, count=3)  # condition number 15.5
    with pytest.raises(CalibrationError, match="condition number 15.5 exceeds 10"):
        plan_orientations(start, "cone", tilt_deg=12.0, count=3, max_condition_number=10.0)
    with pytest.raises(CalibrationError, match="pattern must be one of cone, axes"):
        plan_orientations(start, "spiral")


def _cycle_samples(rotations, positions):
    samples = np.zeros(len(rotations), CYCLE_SAMPLE_DTYPE)
    for i, (R, p) in enumerate(zip(rotations, positions)):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, p
        samples["msr_cart_pos"][i] = matrix_to_frame(T)
    return samples


def test_window_orientation_is_the_chordal_mean_and_its_motion_the_largest_deviation():
    R_msr_sensor = Rotation.from_euler("z", 30, degrees=True).as_matrix()
    centre = Rotation.from_euler("xyz", [10, -20, 35], degrees=True)
    wobble = Rotation.from_rotvec(np.radians([[0.1, 0, 0], [-0.1, 0, 0], [0, 0.05, 0], [0, -0.05, 0]]))
    rotations = ((centre * wobble) * Rotation.from_matrix(R_msr_sensor).inv()).as_matrix()
    positions = np.array([[0.5, 0, 0.3], [0.5, 0, 0.3], [0.5004, 0, 0.3], [0.4996, 0, 0.3]])
    window = measure_window(_cycle_samples(rotations, positions), R_msr_sensor)
    # float32 frames: the mean is the centre to about 1e-5 deg
    assert np.degrees((Rotation.from_matrix(window.R_base_sensor) * centre.inv()).magnitude()) < 1e-4
    assert window.motion_deg == pytest.approx(0.1, abs=1e-4)
    assert window.motion_m == pytest.approx(0.0004, abs=1e-7)
    assert window.is_still(0.2, 0.001) and not window.is_still(0.05, 0.001) and not window.is_still(0.2, 0.0003)
    np.testing.assert_allclose(window.rotations_base_sensor(R_msr_sensor), (centre * wobble).as_matrix(), atol=1e-6)
