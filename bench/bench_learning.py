"""Benchmarks of the learning core, side by side with movement_primitives (bench-only).

Run: .venv/bin/python bench/bench_learning.py   (prints `BENCH <name> <value> <unit>` lines)

Timings are medians over repeats on one BLAS thread; ratios compare with movement_primitives'
DMP measured in the same run (fit: `imitate`; rollout: `open_loop` with its fastest
rk4-cython stepper). Our "warm" figures reuse the cached basis/response matrices of an
earlier call with the same (samples, dt, duration, kernels); "cold" figures clear the caches.
"""
import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"  # before numpy is imported

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository root: tests.learning.demos

import numpy as np

from appliance.learning import forcing_term, transformation_system
from appliance.learning import (LearningRateModel, active_incremental_learning, fit_dmp,
                                fit_empirical_bayes, fit_quaternion_dmp, polynomial_features,
                                run_via_point_study, structured_covariance, structured_prior_scale)
from appliance.learning.incremental import IncrementalLearner, SkillDatabase
from appliance.learning.tasks import PolynomialSkillTask


def bench(name: str, value: float, unit: str) -> None:
    print(f"BENCH {name} {value:.6g} {unit}", flush=True)


def median_time(function, repeats: int = 30, before=None) -> float:
    samples = []
    for _ in range(repeats):
        if before:
            before()
        start = time.perf_counter()
        function()
        samples.append(time.perf_counter() - start)
    return float(np.median(samples))


def import_movement_primitives():
    """The peer library (the bench extra installs it with pytransform3d)."""
    try:
        from movement_primitives.dmp import DMP as ReferenceDMP
    except ImportError as error:
        print(f"note: movement_primitives unavailable ({error}); no ratios", file=sys.stderr)
        return None
    return ReferenceDMP


def eight_dim_demo(n_samples: int = 1000):
    t = np.linspace(0.0, 1.0, n_samples)
    u = 10 * t ** 3 - 15 * t ** 4 + 6 * t ** 5
    y = np.column_stack([np.sin((d + 1) * np.pi * u) * 0.1 + (0.1 * d) * u for d in range(8)])
    return t, y


def bench_dmp(reference) -> None:
    t, y = eight_dim_demo()
    dt = t[1] - t[0]
    clear = lambda: (forcing_term.basis_on_grid.cache_clear(), transformation_system.linear_response.cache_clear())
    for n_kernels in (14, 50):
        fit_dmp(t, y, n_kernels)
        ours = median_time(lambda: fit_dmp(t, y, n_kernels))
        cold = median_time(lambda: fit_dmp(t, y, n_kernels), repeats=10, before=clear)
        bench(f"dmp_fit_8d_1000_{n_kernels}k", ours * 1e3, "ms")
        bench(f"dmp_fit_8d_1000_{n_kernels}k_cold", cold * 1e3, "ms")
        if reference:
            ref = reference(n_dims=8, execution_time=1.0, dt=dt, n_weights_per_dim=n_kernels)
            theirs = median_time(lambda: ref.imitate(t, y), repeats=10)
            bench(f"movement_primitives_fit_8d_1000_{n_kernels}k", theirs * 1e3, "ms")
            bench(f"dmp_fit_speedup_{n_kernels}k", theirs / ours, "x")
            bench(f"dmp_fit_speedup_{n_kernels}k_cold", theirs / cold, "x")
    model = fit_dmp(t, y, 50)
    model.rollout(dt, n_steps=1000)
    ours = median_time(lambda: model.rollout(dt, n_steps=1000))
    cold = median_time(lambda: model.rollout(dt, n_steps=1000), repeats=10, before=clear)
    bench("dmp_rollout_8d_1000_steps", ours * 1e3, "ms")
    bench("dmp_rollout_8d_1000_steps_cold", cold * 1e3, "ms")
    batch = model.weights + np.random.default_rng(0).normal(0, 1, (10,) + model.weights.shape)
    bench("dmp_rollout_8d_1000_steps_batch10", median_time(lambda: model.rollout(dt, n_steps=1000, weights=batch)) * 1e3, "ms")
    if reference:
        ref = reference(n_dims=8, execution_time=1.0, dt=dt, n_weights_per_dim=50)
        ref.imitate(t, y)
        for stepper in ("rk4-cython", "euler-cython"):
            ref.open_loop(step_function=stepper)
            theirs = median_time(lambda: ref.open_loop(step_function=stepper), repeats=10)
            bench(f"movement_primitives_open_loop_{stepper}", theirs * 1e3, "ms")
            bench(f"dmp_rollout_speedup_vs_{stepper}", theirs / ours, "x")
            bench(f"dmp_rollout_speedup_vs_{stepper}_cold", theirs / cold, "x")


def bench_reproduction() -> None:
    from tests.learning.demos import planing_stroke, reaching_with_force
    t, y = reaching_with_force()
    rolled = fit_dmp(t, y, 50).rollout(t[1] - t[0]).positions
    error = np.sqrt(np.mean((rolled - y) ** 2, axis=0)) / np.ptp(y, axis=0)
    for name, value in zip(("x", "y", "z", "fz"), error):
        bench(f"dmp_rmse_50k_reaching_{name}", 100 * value, "%range")
    t, y = planing_stroke()
    for method in ("lwr", "least_squares"):
        rolled = fit_dmp(t, y, 14, method=method).rollout(t[1] - t[0]).positions
        error = np.sqrt(np.mean((rolled - y) ** 2, axis=0)) / np.ptp(y, axis=0)
        for name, value in zip(("along", "fz"), error):
            bench(f"dmp_rmse_14k_planing_{method}_{name}", 100 * value, "%range")
    from scipy.spatial.transform import Rotation
    tq = np.linspace(0.0, 2.0, 1001)
    s = 10 * (tq / 2) ** 3 - 15 * (tq / 2) ** 4 + 6 * (tq / 2) ** 5
    q = Rotation.from_rotvec(np.column_stack([0.8 * s, 0.5 * np.sin(np.pi * s), -0.6 * s ** 2])).as_quat()
    quat_dmp = fit_quaternion_dmp(tq, q, 50)
    _, rolled_q, _ = quat_dmp.rollout(tq[1] - tq[0])
    angle = np.degrees(np.linalg.norm((Rotation.from_quat(rolled_q) * Rotation.from_quat(q).inv()).as_rotvec(), axis=1))
    bench("quaternion_dmp_max_error_50k", float(angle.max()), "deg")
    bench("quaternion_dmp_rollout_1001_steps", median_time(lambda: quat_dmp.rollout(tq[1] - tq[0]), repeats=10) * 1e3, "ms")


def bench_structured_noise() -> None:
    from tests.learning.demos import planing_stroke
    from appliance.learning import Exploration
    t, y = planing_stroke()
    model = fit_dmp(t, y, 14)
    structured = structured_covariance(14, 1.0)
    diagonal = np.trace(structured) / 14 * np.eye(14)  # same mean per-weight variance
    dt = t[1] - t[0]
    nominal = model.rollout(dt).accelerations[:, 1]
    power = []
    for cov in (structured, diagonal):
        noise = Exploration(2, 14, {1: cov}, seed=3).sample(500)
        rolled = model.rollout(dt, weights=model.weights + 200.0 * noise).accelerations[:, :, 1]
        power.append(np.mean((rolled - nominal) ** 2))
    bench("structured_vs_diagonal_noise_acceleration_power_ratio", power[0] / power[1], "ratio")


def eb_database(n_dims: int, k: int, seed: int = 0):
    """K samples of 20-kernel DMP weights per dimension, quadratic in the task parameter plus
    smooth noise (the shape of a ball-in-a-cup database), with the structured prior."""
    rng = np.random.default_rng(seed)
    factor = np.linalg.cholesky(structured_covariance(20, 1.0) + 1e-12 * np.eye(20))
    smooth = np.kron(np.eye(n_dims), factor)
    n_w = 20 * n_dims
    phi = polynomial_features(np.linspace(-1.0, 1.0, k)[:, None], min(3, k))
    w = phi @ (smooth @ rng.normal(0, 3, (n_w, phi.shape[1]))).T + 0.05 * rng.normal(size=(k, n_w)) @ smooth.T
    return phi, w, structured_prior_scale(20, n_dims, 0.002 * np.var(w))


def bench_empirical_bayes() -> None:
    """One EB fit per database (goal: < 50 ms for N_w 40 and 60, K up to 20, one core).
    The main figure is the process' CPU time (one BLAS thread), which other load on the
    shared machine does not inflate; `_wall` is the wall-clock median beside it."""
    worst = worst_wall = 0.0
    for n_dims in (2, 3):
        for k in (3, 5, 12, 20):
            phi, w, lam = eb_database(n_dims, k)
            blocks = [20] * n_dims
            fit = fit_empirical_bayes(phi, w, lam, blocks=blocks)
            cpu, wall = [], []
            for _ in range(10):
                start_cpu, start_wall = time.process_time(), time.perf_counter()
                fit_empirical_bayes(phi, w, lam, blocks=blocks)
                cpu.append(time.process_time() - start_cpu)
                wall.append(time.perf_counter() - start_wall)
            worst, worst_wall = max(worst, float(np.median(cpu))), max(worst_wall, float(np.median(wall)))
            name = f"eb_fit_{20 * n_dims}_weights_{k}_samples"
            bench(name, float(np.median(cpu)) * 1e3, "ms")
            bench(f"{name}_wall", float(np.median(wall)) * 1e3, "ms")
            bench(f"{name}_iterations", fit.iterations, "iterations")
    bench("eb_fit_worst_of_40_and_60_weights", worst * 1e3, "ms")
    bench("eb_fit_worst_of_40_and_60_weights_wall", worst_wall * 1e3, "ms")
    bench("eb_fit_speedup_vs_thesis_20s", 20.0 / worst, "x")


def bench_policy_search() -> None:
    seeds = range(10)
    for method in ("pi2", "episodic_pi2", "power", "cma"):
        start = time.perf_counter()
        result = run_via_point_study(method, seeds, n_updates=30)
        elapsed = time.perf_counter() - start
        below = result.costs < 0.1
        first = np.where(below.any(axis=1), below.argmax(axis=1), result.costs.shape[1])
        bench(f"via_point_{method}_initial_cost", float(np.median(result.costs[:, 0])), "cost")
        bench(f"via_point_{method}_updates_to_cost_0.1_max", float(first.max()), "updates")
        bench(f"via_point_{method}_updates_to_cost_0.1_median", float(np.median(first)), "updates")
        bench(f"via_point_{method}_cost_after_25_median", float(np.median(result.costs[:, 25])), "cost")
        bench(f"via_point_{method}_cost_after_25_max", float(result.costs[:, 25].max()), "cost")
        bench(f"via_point_{method}_via_distance_after_25_max", 1e3 * float(result.via_distances_m[:, 25].max()), "mm")
        bench(f"via_point_{method}_wall_time_10_seeds", elapsed, "s")


def bench_active_learning() -> None:
    coefficients = np.array([[0.0] * 6, [1.0, 0.8, 0.6, 0.4, 0.2, 0.1]])
    task = PolynomialSkillTask(coefficients, centre=5.0, scale=5.0, width=1.0, tolerance=0.3)
    grid = np.arange(0.0, 11.0)
    rate = LearningRateModel(a=-0.15, b=0.0, c=1.0)
    for selection in ("active", "random"):
        fractions, updates_to_full = [], []
        for seed in range(5):
            database = SkillDatabase()
            database.add(5.0, task.ideal_weights(5.0))
            learner = IncrementalLearner(task, database, structured_prior_scale(6, 1, 0.3),
                                         replace_within=0.5, seed=seed)
            history = active_incremental_learning(learner, task, grid, rate, n_iterations=20,
                                                  delta=2, rollouts_per_update=10,
                                                  selection=selection, seed=seed)
            fractions.append(history[-1].success_fraction if history else 1.0)
            full = [i + 1 for i, step in enumerate(history) if step.success_fraction == 1.0]
            updates_to_full.append(2 * full[0] if full else np.inf)
        bench(f"active_learning_{selection}_success_fraction_after_20_tasks_mean", float(np.mean(fractions)), "fraction")
        bench(f"active_learning_{selection}_runs_reaching_full_range", float(np.isfinite(updates_to_full).sum()), "of_5")


def main() -> None:
    reference = import_movement_primitives()
    bench_dmp(reference)
    bench_reproduction()
    bench_structured_noise()
    bench_empirical_bayes()
    bench_policy_search()
    bench_active_learning()


if __name__ == "__main__":
    main()
