"""Discrete multi-dimensional DMPs on one canonical system (LEARNING.md 1).

A DMP is three parts, each in its own module:

- the canonical system (`canonical_system`): tau dz/dt = -alpha_z z, z(0) = 1, tau = duration;
- the forcing term (`forcing_term`): f(z) = (sum_n psi_n(z) w_n / sum_n psi_n(z)) z s;
- the transformation system (`transformation_system`): tau dv/dt = alpha (beta (g - x) - v) + f,
  tau dx/dt = v, beta = alpha / 4 (critical damping).

This module puts them together: fitting a demonstration (`fit_dmp`) and rolling out (`DMP`).

Spatial scaling s is chosen per dimension (`Scaling`): the thesis' s = g - x0 is zero for
the normal-force dimension (0 N at start and end), which would kill the forcing term, so
"auto" uses g - x0 only where it is large against the demonstration's amplitude and the
fixed demonstration amplitude elsewhere.

Rollout is vectorised and deterministic: the phase is known in closed form, so the forcing
term over the whole rollout is one matrix product with a cached basis matrix, and the
transformation system is integrated by its fast path (`transformation_system.integrate`,
tested equal to the step-by-step `integrate_reference`).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal, Sequence

import numpy as np

from ._validate import as_finite_array
from .canonical_system import canonical_alpha
from .derivatives import resolve_window, savgol_first_second
from .errors import LearningError
from .forcing_term import FitMethod, basis_on_grid, fit_forcing_weights
from .transformation_system import (DEFAULT_ALPHA, Integrator, forcing_target, integrate,
                                    integrate_reference)

Scaling = Literal["auto", "goal", "amplitude", "unit"]
# "auto" scaling uses g - x0 where |g - x0| is at least this fraction of the demo amplitude.
AUTO_GOAL_FRACTION = 0.1


@dataclass(frozen=True)
class Trajectory:
    """A sampled trajectory: times (T,) s; positions, velocities (per s), accelerations (per s^2)
    with shape (T, D), or (K, T, D) for a batch of K rollouts."""
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray


@dataclass
class DMP:
    """A fitted discrete DMP with D dimensions sharing one canonical system.

    weights: (D, N) forcing-term weights. start, goal: (D,) in the dimension's units.
    duration_s: demonstration duration tau. scaling: per-dimension scaling mode actually in
    use ("goal", "amplitude" or "unit"). amplitude: (D,) demonstration range used by
    "amplitude" scaling.
    """
    weights: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    duration_s: float
    scaling: tuple[str, ...]
    amplitude: np.ndarray
    alpha: float = DEFAULT_ALPHA
    alpha_z: float = field(default_factory=canonical_alpha)
    integrator: Integrator = "exact"

    @property
    def n_dims(self) -> int:
        return self.weights.shape[0]

    @property
    def n_kernels(self) -> int:
        return self.weights.shape[1]

    def scale_factors(self, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Spatial scaling s per dimension for a rollout from `start` to `goal`."""
        factors = np.ones(self.n_dims)
        for d, mode in enumerate(self.scaling):
            if mode == "goal":
                factors[d] = goal[d] - start[d]
            elif mode == "amplitude":
                factors[d] = self.amplitude[d]
        return factors

    def basis(self, dt_s: float, duration_s: float | None = None,
              n_steps: int | None = None) -> np.ndarray:
        """Forcing basis (T, N) of this DMP at t_k = k dt (read-only, cached)."""
        tau = self.duration_s if duration_s is None else float(duration_s)
        steps = _steps(tau, dt_s) if n_steps is None else int(n_steps)
        return basis_on_grid(steps, float(dt_s), tau, self.n_kernels, self.alpha_z)[0]

    def rollout(self, dt_s: float, duration_s: float | None = None, start=None, goal=None,
                weights=None, n_steps: int | None = None, start_velocity=None) -> Trajectory:
        """Integrate the DMP at control period dt_s.

        duration_s changes the movement time (time scaling); start/goal change the start and
        goal; weights (D, N) or a batch (K, D, N) replace the fitted weights. n_steps defaults
        to round(duration / dt) + 1 samples (t = 0 .. duration). start_velocity is in units/s.
        Returns a Trajectory with (T, D) arrays, or (K, T, D) for batched weights.
        """
        tau = self.duration_s if duration_s is None else float(duration_s)
        if tau <= 0 or dt_s <= 0:
            raise LearningError(f"duration_s and dt_s must be positive, got {tau} and {dt_s}")
        steps = _steps(tau, dt_s) if n_steps is None else int(n_steps)
        if steps < 2:
            raise LearningError(f"a rollout needs at least 2 steps, got {steps}")
        x0 = self.start if start is None else _vector(start, self.n_dims, "start")
        g = self.goal if goal is None else _vector(goal, self.n_dims, "goal")
        w = self.weights if weights is None else np.asarray(weights, dtype=float)
        if w.shape[-2:] != self.weights.shape or w.ndim not in (2, 3):
            raise LearningError(f"weights must have shape {self.weights.shape} or (K, "
                                f"{self.n_dims}, {self.n_kernels}), got {w.shape}")
        v0 = np.zeros(self.n_dims) if start_velocity is None else \
            tau * _vector(start_velocity, self.n_dims, "start_velocity")
        basis = basis_on_grid(steps, float(dt_s), tau, self.n_kernels, self.alpha_z)[0]
        # forcing (..., D, T): one matrix product over all steps
        forcing = np.matmul(w, basis.T) * self.scale_factors(x0, g)[:, None]
        x, v, scaled_accel = integrate(forcing, x0, v0, g, self.alpha, tau, dt_s, self.integrator)
        times = np.arange(steps) * dt_s
        return Trajectory(times=times, positions=x, velocities=v / tau, accelerations=scaled_accel / tau ** 2)

    def rollout_reference(self, dt_s: float, n_steps: int | None = None) -> Trajectory:
        """The fitted rollout (start, goal, duration and weights of this DMP) by the step-by-step
        integrator of the equations (`transformation_system.integrate_reference`): slow, the
        definition `rollout` is tested against."""
        steps = _steps(self.duration_s, dt_s) if n_steps is None else int(n_steps)
        forcing = self.weights @ self.basis(dt_s, n_steps=steps).T * self.scale_factors(self.start, self.goal)[:, None]
        x, v, scaled_accel = integrate_reference(forcing, self.start, np.zeros(self.n_dims), self.goal, self.alpha,
                                                 self.duration_s, dt_s, self.integrator)
        return Trajectory(times=np.arange(steps) * dt_s, positions=x, velocities=v / self.duration_s,
                          accelerations=scaled_accel / self.duration_s ** 2)

    def with_weights(self, weights: np.ndarray) -> "DMP":
        """A copy of this DMP with other weights (D, N)."""
        w = np.asarray(weights, dtype=float)
        if w.shape != self.weights.shape:
            raise LearningError(f"weights must have shape {self.weights.shape}, got {w.shape}")
        return replace(self, weights=w.copy())

    def to_dict(self) -> dict:
        """JSON-serialisable parameters."""
        return {"weights": self.weights.tolist(), "start": self.start.tolist(),
                "goal": self.goal.tolist(), "duration_s": self.duration_s,
                "scaling": list(self.scaling), "amplitude": self.amplitude.tolist(),
                "alpha": self.alpha, "alpha_z": self.alpha_z, "integrator": self.integrator}

    @classmethod
    def from_dict(cls, data: dict) -> "DMP":
        try:
            return cls(weights=np.asarray(data["weights"], dtype=float),
                       start=np.asarray(data["start"], dtype=float),
                       goal=np.asarray(data["goal"], dtype=float),
                       duration_s=float(data["duration_s"]), scaling=tuple(data["scaling"]),
                       amplitude=np.asarray(data["amplitude"], dtype=float),
                       alpha=float(data["alpha"]), alpha_z=float(data["alpha_z"]),
                       integrator=data["integrator"])
        except KeyError as missing:
            raise LearningError(f"DMP dictionary lacks the key {missing}") from None


def fit_dmp(times_s, positions, n_kernels: int, scaling: Scaling | Sequence[Scaling] = "auto",
            alpha: float = DEFAULT_ALPHA, alpha_z: float | None = None,
            integrator: Integrator = "exact", method: FitMethod = "lwr",
            derivative_window: int | None = None, velocities=None, accelerations=None) -> DMP:
    """Fit a D-dimensional DMP to one demonstration.

    times_s: (T,) sample times in seconds (uniformly spaced; resampled onto a uniform grid if
    not). positions: (T, D), or (T,) for one dimension. Derivatives are estimated with a
    Savitzky-Golay filter (`derivatives`: cubic, `derivative_window` samples, default ~1 % of
    the samples, at least 5; 0 or 1 means plain central differences), unless
    velocities/accelerations (T, D) are given. method "lwr" is the thesis' locally weighted regression (eq. 3.1-3.4),
    w_n = (s^T Psi_n f) / (s^T Psi_n s) with s_t = z_t s; "least_squares" solves the global
    least-squares problem on the normalised basis instead (tighter reproduction).
    """
    times = as_finite_array(times_s, "times_s", ndim=1)
    pos = as_finite_array(positions, "positions")
    if pos.ndim == 1:
        pos = pos[:, None]
    if pos.ndim != 2 or pos.shape[0] != times.shape[0]:
        raise LearningError(f"positions must have shape (T, D) with T = {times.shape[0]}, "
                            f"got {pos.shape}")
    if times.shape[0] < 5:
        raise LearningError(f"a demonstration needs at least 5 samples, got {times.shape[0]}")
    steps_dt = np.diff(times)
    if np.any(steps_dt <= 0):
        raise LearningError("times_s must be strictly increasing")
    dt = float((times[-1] - times[0]) / (times.shape[0] - 1))
    if np.ptp(steps_dt) > 1e-3 * dt:
        uniform = times[0] + dt * np.arange(times.shape[0])
        pos = np.column_stack([np.interp(uniform, times, pos[:, d]) for d in range(pos.shape[1])])
        if velocities is not None or accelerations is not None:
            raise LearningError("velocities/accelerations need uniformly spaced times_s")
    n_samples, n_dims = pos.shape
    tau = dt * (n_samples - 1)
    alpha_z = canonical_alpha() if alpha_z is None else float(alpha_z)
    vel, acc = _derivatives(pos, dt, derivative_window, velocities, accelerations)
    start, goal = pos[0].copy(), pos[-1].copy()
    amplitude = np.ptp(pos, axis=0)
    modes = _resolve_scaling(scaling, n_dims, start, goal, amplitude)
    f_target = forcing_target(pos, vel, acc, goal, alpha, tau)
    basis, psi = basis_on_grid(n_samples, dt, tau, n_kernels, alpha_z)
    dmp = DMP(weights=np.zeros((n_dims, n_kernels)), start=start, goal=goal, duration_s=tau,
              scaling=modes, amplitude=amplitude, alpha=alpha, alpha_z=alpha_z,
              integrator=integrator)
    s = dmp.scale_factors(start, goal)
    if np.any(np.abs(s) < 1e-12):
        bad = [d for d in range(n_dims) if abs(s[d]) < 1e-12]
        raise LearningError(f"spatial scaling is zero for dimensions {bad}: use scaling "
                            f"'amplitude' or 'unit' there (start equals goal)")
    dmp.weights = fit_forcing_weights(basis, psi, f_target, method) / s[:, None]
    return dmp


def _steps(duration_s: float, dt_s: float) -> int:
    return int(round(duration_s / dt_s)) + 1


def _vector(value, n_dims: int, name: str) -> np.ndarray:
    array = as_finite_array(value, name).reshape(-1)
    if array.shape != (n_dims,):
        raise LearningError(f"{name} must have {n_dims} entries, got {array.shape[0]}")
    return array


def _resolve_scaling(scaling, n_dims: int, start: np.ndarray, goal: np.ndarray,
                     amplitude: np.ndarray) -> tuple[str, ...]:
    modes = [scaling] * n_dims if isinstance(scaling, str) else list(scaling)
    if len(modes) != n_dims:
        raise LearningError(f"scaling needs one mode per dimension ({n_dims}), got {len(modes)}")
    resolved = []
    for d, mode in enumerate(modes):
        if mode not in ("auto", "goal", "amplitude", "unit"):
            raise LearningError(f"unknown scaling mode {mode!r} for dimension {d}")
        if mode == "auto":
            if amplitude[d] > 0 and abs(goal[d] - start[d]) >= AUTO_GOAL_FRACTION * amplitude[d]:
                mode = "goal"
            else:
                mode = "amplitude" if amplitude[d] > 0 else "unit"
        resolved.append(mode)
    return tuple(resolved)


def _derivatives(pos: np.ndarray, dt: float, window: int | None, velocities,
                 accelerations) -> tuple[np.ndarray, np.ndarray]:
    window = resolve_window(pos.shape[0], window)
    if velocities is None and accelerations is None and window:
        return savgol_first_second(pos, window, dt)
    if velocities is not None:
        vel = as_finite_array(velocities, "velocities").reshape(pos.shape)
    elif window:
        vel = savgol_first_second(pos, window, dt)[0]
    else:
        vel = np.gradient(pos, dt, axis=0)
    if accelerations is not None:
        acc = as_finite_array(accelerations, "accelerations").reshape(pos.shape)
    elif window:
        acc = savgol_first_second(pos, window, dt)[1]
    else:
        acc = np.gradient(vel, dt, axis=0)
    return vel, acc
