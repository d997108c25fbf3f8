"""The transformation system of a discrete DMP (LEARNING.md 1).

    tau dv/dt = alpha (beta (g - x) - v) + f(z),   tau dx/dt = v,   beta = alpha / 4,

per dimension, with x the position (the dimension's units), v = tau dx/dt the scaled velocity
and f the forcing term. beta = alpha / 4 is critical damping. The thesis prints
"beta_x = 4 alpha_x", which contradicts its own critical-damping statement; LEARNING.md 1 says
use beta = alpha / 4, which is what this module does.

Two integrators of the same equations, both on the grid t_k = k dt:

- `integrate_reference` steps the equations one sample at a time, as written above: forward
  Euler (the thesis' integrator), or the exact zero-order-hold step (f held constant over a
  step). It is the readable definition and the test oracle.
- `integrate` is the fast path every rollout uses. The system is linear and time-invariant, so
  its discretisation is a second-order linear recurrence: the forced response is
  `scipy.signal.lfilter` over the whole drive signal (all dimensions and a batch of rollouts
  at once), plus a cached free response to the start state. The tests hold it equal to the
  reference to 1e-9.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Literal

import numpy as np
import scipy.linalg
import scipy.signal

from .errors import LearningError

Integrator = Literal["exact", "euler"]

DEFAULT_ALPHA = 25.0


def forcing_target(positions: np.ndarray, velocities: np.ndarray, accelerations: np.ndarray,
                   goal: np.ndarray, alpha: float, duration_s: float) -> np.ndarray:
    """The forcing term (T, D) that makes the system follow a demonstration: the equations solved
    for f with v = tau dx/dt, f = tau^2 d2x/dt2 - alpha (beta (g - x) - tau dx/dt)."""
    beta = alpha / 4.0
    tau = duration_s
    return tau ** 2 * accelerations - alpha * (beta * (goal - positions) - tau * velocities)


def discretise(alpha: float, duration_s: float, dt_s: float,
               integrator: Integrator) -> tuple[np.ndarray, np.ndarray]:
    """(Ad (2, 2), Bd (2,)) of the step [x, v]_{k+1} = Ad [x, v]_k + Bd (alpha beta g + f_k)."""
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


@dataclass(frozen=True)
class LinearResponse:
    """Discrete response of the system: x_k = free_x[k] @ [x0, v0] + lfilter(num_x, den, u)_k,
    the same for v with free_v and num_v; u_k = alpha beta g + f_k."""
    num_x: np.ndarray
    num_v: np.ndarray
    den: np.ndarray
    free_x: np.ndarray  # (T, 2) rows C_x Ad^k
    free_v: np.ndarray  # (T, 2) rows C_v Ad^k


@lru_cache(maxsize=64)
def linear_response(alpha: float, duration_s: float, dt_s: float, n_steps: int,
                    integrator: Integrator) -> LinearResponse:
    """The transfer functions and free responses of `n_steps` samples (cached)."""
    a_disc, b_disc = discretise(alpha, duration_s, dt_s, integrator)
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
    return LinearResponse(num_x=num_x[0], num_v=num_v[0], den=den,
                          free_x=powers[:, 0, :].copy(), free_v=powers[:, 1, :].copy())


def integrate(forcing: np.ndarray, start: np.ndarray, start_velocity: np.ndarray, goal: np.ndarray,
              alpha: float, duration_s: float, dt_s: float,
              integrator: Integrator = "exact") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The fast path. forcing (..., D, T) on the grid t_k = k dt_s (a leading batch axis is
    allowed); start, goal (D,); start_velocity (D,) the scaled v0 = tau dx/dt(0).

    Returns (x, v, dv/dt * tau) each (..., T, D): positions, scaled velocities tau dx/dt and
    tau^2 d2x/dt2 (divide by tau and tau^2 for per-second units).
    """
    n_steps = forcing.shape[-1]
    response = linear_response(alpha, duration_s, float(dt_s), n_steps, integrator)
    beta = alpha / 4.0
    drive = forcing + (alpha * beta * goal)[:, None]
    state0 = np.stack([start, start_velocity])  # (2, D)
    x = scipy.signal.lfilter(response.num_x, response.den, drive, axis=-1)
    v = scipy.signal.lfilter(response.num_v, response.den, drive, axis=-1)
    x = np.swapaxes(x, -1, -2) + response.free_x @ state0
    v = np.swapaxes(v, -1, -2) + response.free_v @ state0
    scaled_accel = alpha * (beta * (goal - x) - v) + np.swapaxes(forcing, -1, -2)
    return x, v, scaled_accel


def integrate_reference(forcing: np.ndarray, start: np.ndarray, start_velocity: np.ndarray,
                        goal: np.ndarray, alpha: float, duration_s: float, dt_s: float,
                        integrator: Integrator = "exact") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The same as `integrate` for one rollout (forcing (D, T)), one step of the equations at a
    time: slow, and the definition the fast path is tested against."""
    beta = alpha / 4.0
    tau = duration_s
    n_dims, n_steps = forcing.shape
    x = np.empty((n_steps, n_dims))
    v = np.empty((n_steps, n_dims))
    if integrator == "exact":
        a_disc, b_disc = discretise(alpha, tau, dt_s, "exact")
    elif integrator != "euler":
        raise LearningError(f"integrator must be 'exact' or 'euler', got {integrator!r}")
    for d in range(n_dims):
        position, velocity = float(start[d]), float(start_velocity[d])
        for k in range(n_steps):
            x[k, d], v[k, d] = position, velocity
            f = forcing[d, k]
            if integrator == "euler":
                dv_dt = (alpha * (beta * (goal[d] - position) - velocity) + f) / tau
                dx_dt = velocity / tau
                position, velocity = position + dt_s * dx_dt, velocity + dt_s * dv_dt
            else:  # exact for f held over the step (zero-order hold)
                position, velocity = (a_disc @ (position, velocity)
                                      + b_disc * (alpha * beta * goal[d] + f))
    scaled_accel = alpha * (beta * (goal - x) - v) + forcing.T
    return x, v, scaled_accel
