"""The forcing term of a DMP and its regression (LEARNING.md 1, thesis eq. 3.1-3.4).

    f(z) = (sum_n psi_n(z) w_n / sum_n psi_n(z)) z s,   psi_n(z) = exp(-h_n (z - c_n)^2),

with the centres c_n evenly spaced in normalised time (0..1) and mapped through the phase,
h_n = 1 / (0.55 (c_{n+1} - c_n))^2 (the last kernel takes its neighbour's width), and s the
spatial scaling of the dimension (the caller multiplies it in). The basis of a rollout grid
is cached: a learning session rolls out the same grid hundreds of times.
"""
from __future__ import annotations

from functools import lru_cache
from typing import Literal

import numpy as np

from .canonical_system import phase
from .errors import LearningError

FitMethod = Literal["lwr", "least_squares"]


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
def basis_on_grid(n_steps: int, dt_s: float, duration_s: float, n_kernels: int,
                  alpha_z: float) -> tuple[np.ndarray, np.ndarray]:
    """(forcing basis (T, N), unnormalised kernels psi (T, N)) at t_k = k dt_s for a movement
    of `duration_s`; cached, read-only arrays."""
    z = phase(np.arange(n_steps) * dt_s, duration_s, alpha_z)
    centres, widths = kernel_centres_widths(n_kernels, alpha_z)
    psi = kernel_activations(z, centres, widths)
    basis = psi * (z / np.sum(psi, axis=1))[:, None]
    basis.setflags(write=False)
    psi.setflags(write=False)
    return basis, psi


def fit_forcing_weights(basis: np.ndarray, psi: np.ndarray, f_target: np.ndarray,
                        method: FitMethod = "lwr") -> np.ndarray:
    """Weights (D, N) with f_target (T, D) ~ basis @ weights.T, for unit spatial scaling
    (divide by s afterwards).

    "lwr": the thesis' locally weighted regression, one kernel at a time,
    w_n = (xi^T Psi_n f) / (xi^T Psi_n xi) with xi_t = z_t; "least_squares": the global
    least-squares problem on the normalised basis (tighter reproduction).
    """
    if method == "lwr":
        z = basis.sum(axis=1)  # the normalised kernels sum to one, leaving the phase
        numerator = psi.T @ (z[:, None] * f_target)          # (N, D)
        denominator = psi.T @ (z ** 2)                         # (N,)
        return (numerator / denominator[:, None]).T
    if method == "least_squares":
        solution, *_ = np.linalg.lstsq(basis, f_target, rcond=None)
        return solution.T
    raise LearningError(f"method must be 'lwr' or 'least_squares', got {method!r}")
