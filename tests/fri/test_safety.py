"""Trajectory check and per-cycle guards, closed-form."""
import math

import numpy as np
import pytest

from drivers.fri.safety import (
    STEP_ROTATION,
    STEP_TRANSLATION,
    SafetyLimits,
    StepLimiter,
    TrajectoryRejected,
    check_trajectory,
    clamp_to_workspace,
    clamp_wrench,
)
from tests.support.fri_fake_krc import frame, trajectory

LIMITS = SafetyLimits()


def line(n=200, dx_per_point=0.0001, dt=0.001, **kw):
    return trajectory([frame(x=0.5 + i * dx_per_point) for i in range(n)], dt=dt, **kw)


def test_a_gentle_line_passes():
    check_trajectory(line(), LIMITS, start_frame=frame())


def _rejected(points, limits=LIMITS, **kw) -> TrajectoryRejected:
    with pytest.raises(TrajectoryRejected) as info:
        check_trajectory(points, limits, **kw)
    return info.value


@pytest.mark.parametrize(
    "axis, value, limit",
    [(0, 1.0, "workspace x max"), (1, -1.0, "workspace y min"), (2, -0.01, "workspace z min"), (2, 1.4, "workspace z max")],
)
def test_workspace_box(axis, value, limit):
    points = line()
    points["cart_pos"][37, 3 + 4 * axis] = value
    err = _rejected(points)
    assert (err.limit, err.index, err.value) == (limit, 37, pytest.approx(value))
    assert limit in str(err) and "point 37" in str(err)


def test_speed():
    points = line(dx_per_point=0.0007)  # 0.7 m/s > 0.6
    err = _rejected(points)
    assert err.limit == "max speed" and err.index == 1 and err.value == pytest.approx(0.7, rel=1e-6)
    assert "max speed" in str(err) and "0.6 m/s" in str(err)


def test_angular_speed():
    points = trajectory([frame(yaw=i * 0.003) for i in range(50)])  # 3 rad/s
    err = _rejected(points)
    assert err.limit == "max angular speed" and err.value == pytest.approx(3.0, rel=1e-4)


def test_the_speeds_the_per_cycle_steps_allow_on_a_slower_cycle():
    # 0.5 mm / 2 mrad per cycle: at 1 ms 0.5 m/s (below the configured 0.6) and the configured
    # 2 rad/s, at 4 ms a quarter of that
    assert LIMITS.setpoint_speeds(0.001) == pytest.approx((0.5, 2.0))
    assert LIMITS.setpoint_speeds(0.004) == pytest.approx((0.125, 0.5))
    brisk = line(dx_per_point=0.0003)  # 0.3 m/s
    check_trajectory(brisk, LIMITS, cycle_s=0.001)
    err = _rejected(brisk, cycle_s=0.004)  # the link's setpoint could not keep up: refused, not left behind
    assert err.limit == "max speed" and err.value == pytest.approx(0.3, rel=1e-6)
    assert "0.125 m/s (max_step_m = 0.0005 m per 4 ms FRI cycle)" in str(err), str(err)
    check_trajectory(brisk, SafetyLimits(max_step_m=0.002), cycle_s=0.004)  # steps raised for the cycle
    turning = trajectory([frame(yaw=i * 0.001) for i in range(50)])  # 1 rad/s
    check_trajectory(turning, LIMITS, cycle_s=0.001)
    err = _rejected(turning, cycle_s=0.004)
    assert err.limit == "max angular speed" and "max_step_rad = 0.002 rad per 4 ms FRI cycle" in str(err), str(err)


def test_acceleration():
    # at rest up to point 99, 0.3 m/s after it: a = 0.3 / 0.001 = 300 m/s^2 at point 99
    xs = [0.5] * 100 + [0.5 + 0.0003 * k for k in range(1, 100)]
    err = _rejected(trajectory([frame(x=x) for x in xs]))
    assert err.limit == "max acceleration" and err.index == 99
    assert err.value == pytest.approx(300.0, rel=1e-6)


def test_force_and_torque():
    points = line()
    points["tcp_ft"][5] = [0, 0, -101, 0, 0, 0]
    err = _rejected(points)
    assert (err.limit, err.index, err.value) == ("max force", 5, pytest.approx(101))
    points["tcp_ft"][5] = [0, 0, -20, 0, 11, 0]
    err = _rejected(points)
    assert (err.limit, err.index, err.value) == ("max torque", 5, pytest.approx(11))


def test_stiffness_and_damping_ranges():
    points = line()
    points["cart_stiffness"][3] = [6000, 0, 0, 0, 0, 0]
    assert _rejected(points).limit == "max translational stiffness"
    points = line()
    points["cart_stiffness"][3] = [0, 0, -1, 0, 0, 0]
    assert _rejected(points).limit == "translational stiffness min"
    points = line()
    points["cart_damping"][3] = 1.2
    assert _rejected(points).limit == "max damping"


def test_time_rotation_finite_start_offset():
    points = line()
    points["t_s"][10] = points["t_s"][9]
    err = _rejected(points)
    assert err.limit == "increasing time t_s" and err.index == 10
    points = line()
    points["cart_pos"][4, 0] = 2.0
    assert _rejected(points).limit == "rotation matrix"
    points = line()
    points["tcp_ft"][8, 2] = np.nan
    err = _rejected(points)
    assert err.limit == "finite tcp_ft" and err.index == 8
    err = _rejected(line(), start_frame=frame(x=0.45))
    assert err.limit == "start offset" and err.value == pytest.approx(0.05)
    assert _rejected(line()[:0]).limit == "point count"


def test_limits_refuse_nonsense():
    with pytest.raises(ValueError, match="max_speed_m_s"):
        SafetyLimits(max_speed_m_s=0)
    with pytest.raises(ValueError, match="workspace box is empty"):
        SafetyLimits(workspace_min_m=(0, 0, 0), workspace_max_m=(1, -1, 1))


def test_step_limiter_ramps_translation_at_the_bound():
    limiter = StepLimiter(0.0005, 0.002)
    current = frame()
    target = frame(x=0.5 + 0.003, y=0.004)  # 5 mm away
    xs = []
    for _ in range(12):
        bits = limiter.step(current, target)
        xs.append(current[[3, 7]].copy())
    dists = np.linalg.norm(np.diff(np.vstack([[0.5, 0.0], xs]), axis=0), axis=1)
    np.testing.assert_allclose(dists[:10], 0.0005, rtol=1e-9)
    np.testing.assert_allclose(xs[9], [0.503, 0.004], atol=1e-12)  # exactly 10 steps
    assert bits == 0 and dists[10] == pytest.approx(0.0, abs=1e-12)


def test_step_limiter_ramps_rotation_at_the_bound():
    limiter = StepLimiter(0.0005, 0.002)
    current = frame()
    target = frame(yaw=0.01)
    flags = [limiter.step(current, target) for _ in range(6)]
    assert flags[:4] == [STEP_ROTATION] * 4 and flags[5] == 0
    np.testing.assert_allclose(current, target, atol=1e-12)
    current = frame()
    limiter.step(current, target)
    assert math.atan2(current[4], current[0]) == pytest.approx(0.002, abs=1e-12)
    r = current.reshape(3, 4)[:, :3]
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)


def test_step_limiter_passes_small_steps_unchanged():
    limiter = StepLimiter(0.0005, 0.002)
    current = frame()
    target = frame(x=0.5003, yaw=0.001)
    assert limiter.step(current, target) == 0
    np.testing.assert_array_equal(current, target)
    assert STEP_TRANSLATION == 1


def test_workspace_and_wrench_clamps():
    f = frame(x=1.2, z=-0.1)
    assert clamp_to_workspace(f, LIMITS)
    assert (f[3], f[11]) == (0.9, 0.0)
    w = np.array([0.0, 160.0, -120.0, 12.0, -11.0, 1.0])  # |F| = 200, twice the limit
    assert clamp_wrench(w, LIMITS)
    np.testing.assert_allclose(w, [0, 80, -60, 10, -10, 1])
    w = np.array([0, 0, -20.0, 0, 0, 0])
    assert not clamp_wrench(w, LIMITS)
