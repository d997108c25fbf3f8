import numpy as np
import pytest

from appliance.learning import LearningError
from appliance.learning.dmp import DMP, fit_dmp
from appliance.learning.transformation_system import integrate, integrate_reference

from .demos import planing_stroke, reaching_with_force


def relative_rmse(actual, expected):
    return np.sqrt(np.mean((actual - expected) ** 2, axis=0)) / np.ptp(expected, axis=0)


def test_fifty_kernels_reproduce_demo_within_one_percent_per_dimension():
    t, y = reaching_with_force()
    dmp = fit_dmp(t, y, 50)
    rollout = dmp.rollout(t[1] - t[0])
    assert rollout.positions.shape == y.shape
    assert np.all(relative_rmse(rollout.positions, y) < 0.01)


def test_force_dimension_with_equal_start_and_goal_uses_amplitude_scaling():
    t, y = reaching_with_force()
    dmp = fit_dmp(t, y, 50)
    assert dmp.scaling == ("goal", "goal", "goal", "amplitude")
    rollout = dmp.rollout(t[1] - t[0])
    assert relative_rmse(rollout.positions[:, 3], y[:, 3]) < 0.01
    assert np.min(rollout.positions[:, 3]) == pytest.approx(-30.0, abs=0.6)
    with pytest.raises(LearningError, match="scaling is zero"):
        fit_dmp(t, y, 50, scaling=["goal"] * 4)


def test_fourteen_kernels_on_planing_stroke():
    t, y = planing_stroke()
    dmp = fit_dmp(t, y, 14)
    error = relative_rmse(dmp.rollout(t[1] - t[0]).positions, y)
    # reported figure (README): about 1 % along the board and 2-3 % on the force
    assert np.all(error < 0.04), error
    least_squares = fit_dmp(t, y, 14, method="least_squares")
    assert np.all(relative_rmse(least_squares.rollout(t[1] - t[0]).positions, y) < error)


def test_converges_to_original_and_new_goal():
    t, y = reaching_with_force()
    dmp = fit_dmp(t, y, 30)
    dt = t[1] - t[0]
    long = dmp.rollout(dt, n_steps=4 * len(t))
    assert np.allclose(long.positions[-1], y[-1], atol=1e-4 * np.ptp(y, axis=0).max())
    new_goal = y[-1] + np.array([0.1, -0.05, 0.02, 0.0])
    moved = dmp.rollout(dt, goal=new_goal, start=y[0] + 0.01, n_steps=4 * len(t))
    assert np.allclose(moved.positions[-1], new_goal, atol=1e-3)
    assert np.allclose(moved.positions[0], y[0] + 0.01)
    assert np.allclose(long.velocities[-1], 0.0, atol=1e-3)


def test_time_scaling_stretches_the_same_path():
    t, y = reaching_with_force()
    dmp = fit_dmp(t, y, 50)
    dt = t[1] - t[0]
    normal = dmp.rollout(dt)
    slow = dmp.rollout(dt, duration_s=2 * dmp.duration_s)
    assert slow.times[-1] == pytest.approx(2 * normal.times[-1])
    assert np.all(relative_rmse(slow.positions[::2], normal.positions) < 2e-3)
    assert np.allclose(slow.velocities[::2], normal.velocities / 2, atol=0.02 * np.abs(normal.velocities).max())


@pytest.mark.parametrize("integrator", ["euler", "exact"])
def test_vectorised_rollout_equals_step_by_step_integration(integrator):
    t, y = reaching_with_force(n_samples=301)
    dmp = fit_dmp(t, y, 20, integrator=integrator)
    dt = t[1] - t[0]
    fast, reference = dmp.rollout(dt), dmp.rollout_reference(dt)
    assert np.allclose(fast.positions, reference.positions, rtol=0, atol=1e-9)
    for name in ("velocities", "accelerations"):
        scale = np.abs(getattr(reference, name)).max()
        assert np.allclose(getattr(fast, name), getattr(reference, name), rtol=0, atol=1e-9 * scale), name


@pytest.mark.parametrize("integrator", ["euler", "exact"])
def test_fast_integrator_equals_the_equations_for_a_batch_a_start_velocity_and_long_horizons(integrator):
    rng = np.random.default_rng(7)
    n_dims, n_steps, tau, dt, alpha = 3, 700, 0.5, 0.002, 25.0
    forcing = 300.0 * rng.normal(size=(4, n_dims, n_steps)).cumsum(axis=-1) / np.sqrt(n_steps)
    start, goal, v0 = rng.normal(size=n_dims), rng.normal(size=n_dims), rng.normal(size=n_dims)
    x, v, a = integrate(forcing, start, v0, goal, alpha, tau, dt, integrator)
    for k in range(4):
        expected = integrate_reference(forcing[k], start, v0, goal, alpha, tau, dt, integrator)
        for got, want in zip((x[k], v[k], a[k]), expected):
            assert np.allclose(got, want, rtol=0, atol=1e-9 * np.abs(want).max())


def test_euler_reference_is_the_thesis_forward_euler_step():
    """One step by hand: v1 = v0 + dt/tau (alpha (beta (g - x0) - v0) + f0), x1 = x0 + dt/tau v0."""
    alpha, tau, dt = 25.0, 2.0, 0.01
    x, v, _ = integrate_reference(np.array([[3.0, 0.0]]), np.array([0.2]), np.array([0.5]), np.array([1.0]),
                                  alpha, tau, dt, "euler")
    assert x[1, 0] == pytest.approx(0.2 + dt / tau * 0.5)
    assert v[1, 0] == pytest.approx(0.5 + dt / tau * (alpha * (alpha / 4 * (1.0 - 0.2) - 0.5) + 3.0))


def test_batch_rollout_matches_single_rollouts_and_is_deterministic():
    t, y = reaching_with_force(n_samples=401)
    dmp = fit_dmp(t, y, 10)
    rng = np.random.default_rng(3)
    batch = dmp.weights + rng.normal(0, 5, size=(4,) + dmp.weights.shape)
    together = dmp.rollout(t[1] - t[0], weights=batch)
    assert together.positions.shape == (4, len(t), 4)
    for k in range(4):
        single = dmp.rollout(t[1] - t[0], weights=batch[k])
        assert np.allclose(together.positions[k], single.positions, atol=1e-12)
        assert np.array_equal(single.positions, dmp.rollout(t[1] - t[0], weights=batch[k]).positions)


def test_dictionary_round_trip_gives_identical_rollout():
    t, y = reaching_with_force(n_samples=401)
    dmp = fit_dmp(t, y, 12)
    again = DMP.from_dict(dmp.to_dict())
    assert np.array_equal(again.rollout(0.01).positions, dmp.rollout(0.01).positions)


def test_bad_inputs_raise_learning_error():
    t, y = reaching_with_force(n_samples=101)
    with pytest.raises(LearningError, match="positions must have shape"):
        fit_dmp(t[:-1], y, 10)
    with pytest.raises(LearningError, match="strictly increasing"):
        fit_dmp(t[::-1], y, 10)
    with pytest.raises(LearningError, match="NaN"):
        fit_dmp(t, np.full_like(y, np.nan), 10)
    dmp = fit_dmp(t, y, 10)
    with pytest.raises(LearningError, match="goal must have 4"):
        dmp.rollout(0.01, goal=[1.0, 2.0])
    with pytest.raises(LearningError, match="weights must have shape"):
        dmp.rollout(0.01, weights=np.zeros((4, 3)))
