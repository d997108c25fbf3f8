import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calibration.errors import FrameError
from calibration.frames import (
    WristFrames,
    as_transform,
    invert_transform,
    make_transform,
    rotate_wrench,
    sign_continuous,
    skew,
    transform_wrench,
)
from drivers.fri.codec import frame_to_matrix, matrix_to_frame

RZ90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def test_fri_frame_is_row_major_rotation_then_position():
    values = [0, -1, 0, 0.5, 1, 0, 0, -0.2, 0, 0, 1, 0.9]
    T = as_transform(frame_to_matrix(values), "FRI frame")
    np.testing.assert_array_equal(T[:3, :3], RZ90)
    np.testing.assert_array_equal(T[:3, 3], [0.5, -0.2, 0.9])
    np.testing.assert_array_equal(T[3], [0, 0, 0, 1])
    np.testing.assert_array_equal(matrix_to_frame(T), values)


def test_fri_frame_float32_round_trip_is_accepted():
    T = make_transform(Rotation.from_euler("xyz", [10, -70, 33], degrees=True).as_matrix(), [0.1, 0.2, 0.3])
    values32 = matrix_to_frame(T).astype(np.float32)
    np.testing.assert_allclose(as_transform(frame_to_matrix(values32), "FRI frame"), T, atol=1e-6)


@pytest.mark.parametrize(
    "values, message",
    [
        ([2, 0, 0, 0, 0, 2, 0, 0, 0, 0, 2, 0], "orthonormal"),
        ([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, np.nan], "NaN"),
        ([-1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0], "reflection"),
    ],
)
def test_bad_fri_frames_are_refused(values, message):
    with pytest.raises(FrameError, match=message):
        as_transform(frame_to_matrix(values), "FRI frame")


def test_a_frame_of_the_wrong_size_is_refused():
    with pytest.raises(ValueError, match="12 values"):
        frame_to_matrix(np.zeros(11))


def test_sign_continuous_flips_each_quaternion_to_its_predecessors_hemisphere():
    q = Rotation.from_euler("z", np.linspace(0, 300, 40)[:, None], degrees=True).as_quat()
    flipped = q * np.where(np.arange(40) % 3 == 1, -1.0, 1.0)[:, None]
    aligned = sign_continuous(flipped)
    assert np.all(np.einsum("ij,ij->i", aligned[1:], aligned[:-1]) > 0)
    np.testing.assert_array_equal(aligned[0], flipped[0])
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", aligned, q)), 1.0)
    assert sign_continuous(q[:1]).shape == (1, 4)


def test_invert_transform_composes_to_identity():
    T = make_transform(Rotation.from_rotvec([0.3, -0.4, 1.1]).as_matrix(), [0.4, -0.1, 0.7])
    np.testing.assert_allclose(T @ invert_transform(T), np.eye(4), atol=1e-12)


def test_wrench_transform_matches_hand_computation():
    # Tool frame rotated 90 deg about sensor z and 0.1 m out along sensor z.
    # 10 N along tool x = sensor y, applied at the tool origin: torque about
    # the sensor origin = (0, 0, 0.1) x (0, 10, 0) = (-1, 0, 0) N*m.
    T_sensor_tool = make_transform(RZ90, [0.0, 0.0, 0.1])
    np.testing.assert_allclose(
        transform_wrench([10, 0, 0, 0, 0, 0], T_sensor_tool), [0, 10, 0, -1, 0, 0], atol=1e-12
    )
    # And a pure 2 N*m torque about tool z stays a torque about sensor z.
    np.testing.assert_allclose(transform_wrench([0, 0, 0, 0, 0, 2], T_sensor_tool), [0, 0, 0, 0, 0, 2], atol=1e-12)
    # Back to the tool frame.
    np.testing.assert_allclose(
        transform_wrench([0, 10, 0, -1, 0, 0], invert_transform(T_sensor_tool)), [10, 0, 0, 0, 0, 0], atol=1e-12
    )


def test_wrench_transform_preserves_power_with_twist_adjoint():
    rng = np.random.default_rng(4)
    R = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    p = rng.normal(size=3)
    wrench_b, v_b, w_b = rng.normal(size=6), rng.normal(size=3), rng.normal(size=3)
    wrench_a = transform_wrench(wrench_b, make_transform(R, p))
    w_a = R @ w_b
    v_a = R @ v_b + np.cross(p, w_a)
    assert wrench_a[:3] @ v_a + wrench_a[3:] @ w_a == pytest.approx(wrench_b[:3] @ v_b + wrench_b[3:] @ w_b)


def test_rotate_wrench_keeps_reference_point():
    np.testing.assert_allclose(rotate_wrench([1, 0, 0, 0, 2, 0], RZ90), [0, 1, 0, -2, 0, 0], atol=1e-12)


def test_wrench_of_wrong_length_is_refused():
    with pytest.raises(FrameError, match="6 elements"):
        transform_wrench([1, 2, 3], np.eye(4))


def test_wrist_chain_composes_flange_sensor_tool():
    T_fs = make_transform(RZ90, [0, 0, 0.03])
    T_st = make_transform(np.eye(3), [0, 0, 0.12])
    frames = WristFrames(T_flange_sensor=T_fs, T_sensor_tool=T_st)
    T_bf = make_transform(np.eye(3), [0.5, 0.0, 0.8])
    np.testing.assert_allclose(frames.base_tool(T_bf)[:3, 3], [0.5, 0.0, 0.95])
    R_bs = Rotation.from_euler("y", 90, degrees=True).as_matrix()
    R_bf = frames.base_flange_for_sensor_rotation(R_bs)
    np.testing.assert_allclose(R_bf @ T_fs[:3, :3], R_bs, atol=1e-12)


def test_wrist_frames_refuse_non_rigid_transform():
    with pytest.raises(FrameError, match="T_sensor_tool"):
        WristFrames(T_flange_sensor=np.eye(4), T_sensor_tool=np.diag([1.0, 1.0, 2.0, 1.0]))


def test_skew_matches_cross_product():
    v, w = np.array([0.3, -1.2, 2.0]), np.array([-0.7, 0.4, 1.1])
    np.testing.assert_allclose(skew(v) @ w, np.cross(v, w), atol=1e-15)
