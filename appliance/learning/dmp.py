"""Discrete multi-dimensional DMPs on one canonical system (LEARNING.md 1).

Phase:      tau dz/dt = -alpha_z z,  z(0) = 1,  tau = duration in seconds.
Transform:  tau dv/dt = alpha (beta (g - x) - v) + f(z),  tau dx/dt = v,
            beta = alpha / 4 (critical damping). The thesis prints "beta_x = 4 alpha_x",
            which contradicts its own critical-damping statement; LEARNING.md 1 says use
            beta = alpha / 4, which is what this module does.
Forcing:    f(z) = (sum_n psi_n(z) w_n / sum_n psi_n(z)) z s,  psi_n = exp(-h_n (z - c_n)^2),
            centres evenly spaced in time, h_n = 1 / (0.55 (c_{n+1} - c_n))^2.

Spatial scaling s is chosen per dimension (`Scaling`): the thesis' s = g - x0 is zero for
the normal-force dimension (0 N at start and end), which would kill the forcing term, so
"auto" uses g - x0 only where it is large against the demonstration's amplitude and the
fixed demonstration amplitude elsewhere.

Rollout is vectorised and deterministic: the phase is known in closed form, so the forcing
term over the whole rollout is one matrix product with a cached basis matrix; the transform
system is linear and time-invariant, so its discretisation (exact zero-order hold, or the
thesis' forward Euler) is a second-order linear recurrence evaluated with
`scipy.signal.lfilter` plus a cached free response to the start state.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Literal, Sequence

import numpy as np
import scipy.linalg
import scipy.signal

from ._validate import as_finite_array
from .errors import LearningError

Scaling = Literal["auto", "goal", "amplitude", "unit"]
Integrator = Literal["exact", "euler"]

DEFAULT_ALPHA = 25.0
DEFAULT_FINAL_PHASE = 0.01
# "auto" scaling uses g - x0 where |g - x0| is at least this fraction of the demo amplitude.
AUTO_GOAL_FRACTION = 0.1


def canonical_alpha(final_phase: float = DEFAULT_FINAL_PHASE) -> float:
    """alpha_z such that the phase has decayed to `final_phase` at t = tau (0.01 -> ln 100)."""
    if not 0.0 < final_phase < 1.0:
        raise LearningError(f"final_phase must be in (0, 1), got {final_phase}")
    return float(np.log(1.0 / final_phase))


def phase(times_s: np.ndarray, duration_s: float, alpha_z: float) -> np.ndarray:
    """Closed-form canonical system z(t) = exp(-alpha_z t / tau)."""
    return np.exp(-alpha_z * np.asarray(times_s, dtype=float) / duration_s)


def kernel_centres_widths(n_kernels: int, alpha_z: float) -> tuple[np.ndarray, np.ndarray]:
    """Phase-space centres (evenly spaced in normalised time 0..1) and widths of the kernels."""
    if n_kernels < 1:
        raise LearningError(f"n_kernels must be >= 1, got {n_kernels}")
    normalised_times = np.linspace(0.0, 1.0, n_kernels)
    centres = np.exp(-alpha_z * normalised_times)
    if n_kernels == 1:
        return centres, np.ones(1)
    widths = np.empty(n_kernels)
    widths[:-1] = 1.0 / (0.55 * np.diff(centres)) ** 2
    widths[-1] = widths[-2]
    return centres, widths


def kernel_activations(z: np.ndarray, centres: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """Unnormalised kernels psi_n(z), shape (len(z), n_kernels)."""
    return np.exp(-widths * (np.asarray(z)[:, None] - centres) ** 2)


def forcing_basis(z: np.ndarray, centres: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """Normalised kernels times phase: f(z) = forcing_basis(z) @ w * s. Shape (len(z), N)."""
    psi = kernel_activations(z, centres, widths)
    return psi * (np.asarray(z) / np.sum(psi, axis=1))[:, None]


@lru_cache(maxsize=64)
def _cached_basis(n_steps: int, dt_s: float, duration_s: float, n_kernels: int,
                  alpha_z: float) -> tuple[np.ndarray, np.ndarray]:
    """(forcing basis (T, N), unnormalised kernels (T, N)) at t_k = k dt; read-only arrays."""
    z = phase(np.arange(n_steps) * dt_s, duration_s, alpha_z)
    centres, widths = kernel_centres_widths(n_kernels, alpha_z)
    psi = kernel_activations(z, centres, widths)
    basis = psi * (z / np.sum(psi, axis=1))[:, None]
    basis.setflags(write=False)
    psi.setflags(write=False)
    return basis, psi


@dataclass(frozen=True)
class _LinearResponse:
    """Discrete response of the transform system: x_k = free_x[k] @ y0 + lfilter(num_x, den, u)."""
    num_x: np.ndarray
    num_v: np.ndarray
    den: np.ndarray
    free_x: np.ndarray  # (T, 2) rows C_x Ad^k
    free_v: np.ndarray  # (T, 2) rows C_v Ad^k


def _discretise(alpha: float, duration_s: float, dt_s: float,
                integrator: Integrator) -> tuple[np.ndarray, np.ndarray]:
    beta = alpha / 4.0
    a_cont = np.array([[0.0, 1.0], [-alpha * beta, -alpha]]) / duration_s
    b_cont = np.array([0.0, 1.0]) / duration_s
    if integrator == "euler":
        return np.eye(2) + dt_s * a_cont, dt_s * b_cont
    if integrator == "exact":
        augmented = np.zeros((3, 3))
        augmented[:2, :2] = a_cont
        augmented[:2, 2] = b_cont
        transition = scipy.linalg.expm(augmented * dt_s)
        return transition[:2, :2], transition[:2, 2]
    raise LearningError(f"integrator must be 'exact' or 'euler', got {integrator!r}")


@lru_cache(maxsize=64)
def _cached_response(alpha: float, duration_s: float, dt_s: float, n_steps: int,
                     integrator: Integrator) -> _LinearResponse:
    a_disc, b_disc = _discretise(alpha, duration_s, dt_s, integrator)
    num_x, den = scipy.signal.ss2tf(a_disc, b_disc[:, None], np.array([[1.0, 0.0]]), np.zeros((1, 1)))
    num_v, _ = scipy.signal.ss2tf(a_disc, b_disc[:, None], np.array([[0.0, 1.0]]), np.zeros((1, 1)))
    # Every entry of Ad^k obeys the characteristic recurrence s_{k+2} + a1 s_{k+1} + a2 s_k = 0
    # (Cayley-Hamilton), so the free responses are impulse responses of 1 / den with
    # numerators fixed by s_0 (identity) and s_1 (Ad).
    impulse = np.zeros(n_steps)
    impulse[0] = 1.0
    first = np.eye(2).reshape(-1)
    second = a_disc.reshape(-1)
    numerators = np.stack([first, second + den[1] * first], axis=1)  # (4, 2)
    entries = np.stack([scipy.signal.lfilter(b, den, impulse) for b in numerators])  # (4, T)
    powers = entries.T.reshape(n_steps, 2, 2)
    return _LinearResponse(num_x=num_x[0], num_v=num_v[0], den=den,
                           free_x=powers[:, 0, :].copy(), free_v=powers[:, 1, :].copy())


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
        return _cached_basis(steps, float(dt_s), tau, self.n_kernels, self.alpha_z)[0]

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
        basis = _cached_basis(steps, float(dt_s), tau, self.n_kernels, self.alpha_z)[0]
        response = _cached_response(self.alpha, tau, float(dt_s), steps, self.integrator)
        s = self.scale_factors(x0, g)
        beta = self.alpha / 4.0
        # forcing (..., D, T): one matrix product over all steps
        forcing = np.matmul(w, basis.T) * s[:, None]
        drive = forcing + (self.alpha * beta * g)[:, None]
        state0 = np.stack([x0, v0])  # (2, D)
        x = scipy.signal.lfilter(response.num_x, response.den, drive, axis=-1)
        v = scipy.signal.lfilter(response.num_v, response.den, drive, axis=-1)
        x = np.swapaxes(x, -1, -2) + response.free_x @ state0
        v = np.swapaxes(v, -1, -2) + response.free_v @ state0
        forcing_t = np.swapaxes(forcing, -1, -2)
        accel = (self.alpha * (beta * (g - x) - v) + forcing_t) / tau ** 2
        times = np.arange(steps) * dt_s
        return Trajectory(times=times, positions=x, velocities=v / tau, accelerations=accel)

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
            integrator: Integrator = "exact", method: Literal["lwr", "least_squares"] = "lwr",
            derivative_window: int | None = None, velocities=None, accelerations=None) -> DMP:
    """Fit a D-dimensional DMP to one demonstration.

    times_s: (T,) sample times in seconds (uniformly spaced; resampled onto a uniform grid if
    not). positions: (T, D), or (T,) for one dimension. Derivatives are estimated with a
    Savitzky-Golay filter (cubic, `derivative_window` samples, default ~1 % of the samples,
    at least 5; 0 means plain central differences), unless velocities/accelerations (T, D)
    are given. method "lwr" is the thesis' locally weighted regression (eq. 3.1-3.4),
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
    beta = alpha / 4.0
    f_target = tau ** 2 * acc - alpha * (beta * (goal - pos) - tau * vel)
    basis, psi = _cached_basis(n_samples, dt, tau, n_kernels, alpha_z)
    dmp = DMP(weights=np.zeros((n_dims, n_kernels)), start=start, goal=goal, duration_s=tau,
              scaling=modes, amplitude=amplitude, alpha=alpha, alpha_z=alpha_z,
              integrator=integrator)
    s = dmp.scale_factors(start, goal)
    if np.any(np.abs(s) < 1e-12):
        bad = [d for d in range(n_dims) if abs(s[d]) < 1e-12]
        raise LearningError(f"spatial scaling is zero for dimensions {bad}: use scaling "
                            f"'amplitude' or 'unit' there (start equals goal)")
    if method == "lwr":
        z = basis.sum(axis=1)  # the normalised kernels sum to one, leaving the phase
        numerator = psi.T @ (z[:, None] * f_target)          # (N, D), divided by s below
        denominator = psi.T @ (z ** 2)                         # (N,)
        weights = (numerator / denominator[:, None]).T / s[:, None]
    elif method == "least_squares":
        solution, *_ = np.linalg.lstsq(basis, f_target, rcond=None)
        weights = solution.T / s[:, None]
    else:
        raise LearningError(f"method must be 'lwr' or 'least_squares', got {method!r}")
    dmp.weights = weights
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
    n_samples = pos.shape[0]
    if window is None:
        window = max(5, int(round(0.01 * n_samples)))
    if window and window % 2 == 0:
        window += 1
    if window and window > n_samples:
        window = n_samples if n_samples % 2 else n_samples - 1
    if velocities is None and accelerations is None and window:
        return _savitzky_golay_first_second(pos, window, dt)
    if velocities is not None:
        vel = as_finite_array(velocities, "velocities").reshape(pos.shape)
    elif window:
        vel = _savitzky_golay_first_second(pos, window, dt)[0]
    else:
        vel = np.gradient(pos, dt, axis=0)
    if accelerations is not None:
        acc = as_finite_array(accelerations, "accelerations").reshape(pos.shape)
    elif window:
        acc = _savitzky_golay_first_second(pos, window, dt)[1]
    else:
        acc = np.gradient(vel, dt, axis=0)
    return vel, acc


@lru_cache(maxsize=16)
def _savgol_matrix(window: int, deriv: int) -> np.ndarray:
    """(window, window) map from samples to the deriv-th derivative (per sample step) of the
    local cubic fit at every position of the window."""
    offsets = np.arange(window, dtype=float)
    vandermonde = offsets[:, None] ** np.arange(4)
    powers = np.arange(4)
    falling = np.ones(4)
    for k in range(deriv):
        falling = falling * (powers - k)
    derivative_rows = np.where(powers >= deriv, falling * offsets[:, None] ** np.maximum(powers - deriv, 0), 0.0)
    matrix = derivative_rows @ np.linalg.pinv(vandermonde)
    matrix.setflags(write=False)
    return matrix


def _savitzky_golay_first_second(samples: np.ndarray, window: int,
                                 dt: float) -> tuple[np.ndarray, np.ndarray]:
    """First and second Savitzky-Golay derivatives (cubic fit, odd window) along axis 0, in
    one pass; the edges use the fit of the first/last window."""
    first, second = _savgol_matrix(window, 1), _savgol_matrix(window, 2)
    half = window // 2
    n_samples = samples.shape[0]
    interior = np.stack([first[half], second[half]], axis=1)  # (window, 2)
    windows = np.lib.stride_tricks.sliding_window_view(samples, window, axis=0)
    both = windows @ interior  # (T - window + 1, D, 2)
    vel = np.empty_like(samples)
    acc = np.empty_like(samples)
    vel[half:n_samples - half] = both[..., 0]
    acc[half:n_samples - half] = both[..., 1]
    head, tail = samples[:window], samples[-window:]
    vel[:half], acc[:half] = first[:half] @ head, second[:half] @ head
    vel[n_samples - half:], acc[n_samples - half:] = first[half + 1:] @ tail, second[half + 1:] @ tail
    return vel / dt, acc / dt ** 2
