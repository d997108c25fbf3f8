import numpy as np

from recorder.conversion import (
    STANDARD_GRAVITY_M_S2,
    ToolLoadCompensator,
    quaternion_xyzw_to_rotation,
    rotation_to_quaternion_xyzw,
    wrench_from_fri_order,
)


def _rot_z(a):
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])


def _rot_x(a):
    return np.array([[1.0, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


def test_quaternions_of_known_rotations():
    R = np.stack((np.eye(3), _rot_z(np.pi / 2), _rot_x(np.pi), _rot_z(np.pi)))
    q = rotation_to_quaternion_xyzw(R)
    h = np.sqrt(0.5)
    np.testing.assert_allclose(q, [[0, 0, 0, 1], [0, 0, h, h], [1, 0, 0, 0], [0, 0, 1, 0]], atol=1e-15)


def test_quaternion_round_trip_over_all_branches():
    rng = np.random.default_rng(1)
    q = rng.normal(size=(2000, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 3] < 0] *= -1
    back = rotation_to_quaternion_xyzw(quaternion_xyzw_to_rotation(q))
    np.testing.assert_allclose(back, q, atol=1e-12)


def test_fri_wrench_order_is_reversed_torques():
    np.testing.assert_array_equal(wrench_from_fri_order(np.array([[1, 2, 3, 6, 5, 4.0]])), [[1, 2, 3, 4, 5, 6]])


def test_tool_load_compensation_closed_form():
    # Sensor z pointing down (flange rotated pi about x), tool of 2 kg, 0.1 m below the sensor origin on its z axis.
    comp = ToolLoadCompensator(mass_kg=2.0, com_sensor_m=np.array([0.0, 0.0, 0.1]))
    R_down = _rot_x(np.pi)[None]
    weight = 2.0 * STANDARD_GRAVITY_M_S2
    measured = np.array([[0.0, 0.0, weight, 0.0, 0.0, 0.0]])  # in sensor axes gravity points along +z
    sensor, base = comp.compensate(measured + [[1.0, 0, 0, 0, 0, 0]], R_down)
    np.testing.assert_allclose(sensor, [[1.0, 0, 0, 0, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(base, [[1.0, 0, 0, 0, 0, 0]], atol=1e-12)  # x stays x under a rotation about x
    # Tilted 90 deg about x: the weight has a lever arm and makes a torque about sensor x.
    R_tilt = _rot_x(np.pi / 2)[None]
    g_sensor = R_tilt[0].T @ np.array([0, 0, -weight])
    tau = np.cross([0, 0, 0.1], g_sensor)
    sensor, base = comp.compensate(np.concatenate((g_sensor, tau))[None], R_tilt)
    np.testing.assert_allclose(sensor, np.zeros((1, 6)), atol=1e-12)
    np.testing.assert_allclose(base, np.zeros((1, 6)), atol=1e-12)


def test_zero_mass_only_rotates_to_base():
    comp = ToolLoadCompensator()
    w = np.array([[1.0, 2.0, 3.0, 0.1, 0.2, 0.3]])
    sensor, base = comp.compensate(w, _rot_z(np.pi / 2)[None])
    np.testing.assert_array_equal(sensor, w)
    np.testing.assert_allclose(base, [[-2.0, 1.0, 3.0, -0.2, 0.1, 0.3]], atol=1e-12)
