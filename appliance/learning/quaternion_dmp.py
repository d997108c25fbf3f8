"""Orientation DMPs (LEARNING.md 1, "Orientation").

Quaternions are scalar-last (x, y, z, w), the order the thesis lists (qx, qy, qz, qw) and
scipy's Rotation uses.

`QuaternionDMP` (default, Ude et al. 2014) keeps unit norm by construction:
    tau d(eta)/dt = alpha (beta 2 log(g * conj(q)) - eta) + f(z),
    tau dq/dt     = 1/2 eta * q,
with eta = tau * omega (angular velocity in the world frame, rad/s) and f a 3-D forcing term
on the shared canonical system. Integration is semi-implicit Euler with the exponential map
q <- exp(dt / (2 tau) eta) * q, which stays on the unit sphere.

`PerComponentQuaternionDMP` is the thesis' encoding: four independent DMPs on qx, qy, qz, qw.
It does not keep unit norm, so its output is normalised after integration; it exists to
reproduce the thesis.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from calibration.frames import sign_continuous

from ._validate import as_finite_array
from .canonical_system import canonical_alpha
from .derivatives import resolve_window, savgol_first
from .dmp import DMP, fit_dmp
from .errors import LearningError
from .forcing_term import FitMethod, basis_on_grid, fit_forcing_weights
from .transformation_system import DEFAULT_ALPHA


def quaternion_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of (..., 4) scalar-last quaternions."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a, dtype=float), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b, dtype=float), -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def quaternion_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate (inverse for unit quaternions) of (..., 4) scalar-last quaternions."""
    q = np.asarray(q, dtype=float)
    return np.concatenate([-q[..., :3], q[..., 3:]], axis=-1)


def quaternion_log(q: np.ndarray) -> np.ndarray:
    """Log map of unit quaternions (..., 4) -> (..., 3): u * angle/2 (takes the short way)."""
    q = np.asarray(q, dtype=float)
    q = np.where(q[..., 3:] < 0, -q, q)
    vec = q[..., :3]
    norm = np.linalg.norm(vec, axis=-1, keepdims=True)
    half_angle = np.arctan2(norm, q[..., 3:])
    factor = np.where(norm > 1e-12, half_angle / np.maximum(norm, 1e-300), 1.0)
    return vec * factor


def quaternion_exp(r: np.ndarray) -> np.ndarray:
    """Exp map (..., 3) -> unit quaternions (..., 4): exp(r) = (sin|r| r/|r|, cos|r|)."""
    r = np.asarray(r, dtype=float)
    norm = np.linalg.norm(r, axis=-1, keepdims=True)
    factor = np.where(norm > 1e-12, np.sin(norm) / np.maximum(norm, 1e-300), 1.0)
    return np.concatenate([r * factor, np.cos(norm)], axis=-1)


@dataclass
class QuaternionDMP:
    """Unit-quaternion DMP. weights (3, N); start, goal unit quaternions (x, y, z, w)."""
    weights: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    duration_s: float
    alpha: float = DEFAULT_ALPHA
    alpha_z: float = field(default_factory=canonical_alpha)

    @property
    def n_kernels(self) -> int:
        return self.weights.shape[1]

    def rollout(self, dt_s: float, duration_s: float | None = None, start=None, goal=None,
                weights=None, n_steps: int | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Integrate at control period dt_s for n_steps samples (default: t = 0 .. duration).
        Returns (times (T,), quaternions (T, 4) unit norm,
        angular velocities (T, 3) rad/s in the world frame)."""
        tau = self.duration_s if duration_s is None else float(duration_s)
        if tau <= 0 or dt_s <= 0:
            raise LearningError(f"duration_s and dt_s must be positive, got {tau} and {dt_s}")
        q0 = self.start if start is None else _unit(start, "start")
        g = self.goal if goal is None else _unit(goal, "goal")
        w = self.weights if weights is None else np.asarray(weights, dtype=float)
        if w.shape != self.weights.shape:
            raise LearningError(f"weights must have shape {self.weights.shape}, got {w.shape}")
        steps = int(round(tau / dt_s)) + 1 if n_steps is None else int(n_steps)
        basis = basis_on_grid(steps, float(dt_s), tau, self.n_kernels, self.alpha_z)[0]
        forcing = (basis @ w.T).tolist()
        beta = self.alpha / 4.0
        gx, gy, gz, gw = (float(c) for c in g)
        qx, qy, qz, qw = (float(c) for c in q0)
        ex = ey = ez = 0.0
        quats = np.empty((steps, 4))
        omegas = np.empty((steps, 3))
        step = dt_s / tau
        for k in range(steps):
            quats[k] = (qx, qy, qz, qw)
            omegas[k] = (ex / tau, ey / tau, ez / tau)
            # error g * conj(q), then its log map (times 2) drives eta
            rx = -gw * qx + gx * qw - gy * qz + gz * qy
            ry = -gw * qy + gx * qz + gy * qw - gz * qx
            rz = -gw * qz - gx * qy + gy * qx + gz * qw
            rw = gw * qw + gx * qx + gy * qy + gz * qz
            if rw < 0.0:
                rx, ry, rz, rw = -rx, -ry, -rz, -rw
            norm = math.sqrt(rx * rx + ry * ry + rz * rz)
            scale = 2.0 * math.atan2(norm, rw) / norm if norm > 1e-12 else 2.0
            fx, fy, fz = forcing[k]
            ex += step * (self.alpha * (beta * rx * scale - ex) + fx)
            ey += step * (self.alpha * (beta * ry * scale - ey) + fy)
            ez += step * (self.alpha * (beta * rz * scale - ez) + fz)
            # q <- exp(dt/(2 tau) eta) * q
            hx, hy, hz = 0.5 * step * ex, 0.5 * step * ey, 0.5 * step * ez
            angle = math.sqrt(hx * hx + hy * hy + hz * hz)
            s = math.sin(angle) / angle if angle > 1e-12 else 1.0
            px, py, pz, pw = hx * s, hy * s, hz * s, math.cos(angle)
            qx, qy, qz, qw = (pw * qx + px * qw + py * qz - pz * qy,
                              pw * qy - px * qz + py * qw + pz * qx,
                              pw * qz + px * qy - py * qx + pz * qw,
                              pw * qw - px * qx - py * qy - pz * qz)
            inv = 1.0 / math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
            qx, qy, qz, qw = qx * inv, qy * inv, qz * inv, qw * inv
        return np.arange(steps) * dt_s, quats, omegas

    def to_dict(self) -> dict:
        return {"weights": self.weights.tolist(), "start": self.start.tolist(),
                "goal": self.goal.tolist(), "duration_s": self.duration_s,
                "alpha": self.alpha, "alpha_z": self.alpha_z}

    @classmethod
    def from_dict(cls, data: dict) -> "QuaternionDMP":
        try:
            return cls(weights=np.asarray(data["weights"], dtype=float),
                       start=np.asarray(data["start"], dtype=float),
                       goal=np.asarray(data["goal"], dtype=float),
                       duration_s=float(data["duration_s"]), alpha=float(data["alpha"]),
                       alpha_z=float(data["alpha_z"]))
        except KeyError as missing:
            raise LearningError(f"QuaternionDMP dictionary lacks the key {missing}") from None


def fit_quaternion_dmp(times_s, quaternions, n_kernels: int, alpha: float = DEFAULT_ALPHA,
                       alpha_z: float | None = None, derivative_window: int | None = None,
                       method: FitMethod = "lwr") -> QuaternionDMP:
    """Fit a QuaternionDMP to a demonstration of unit quaternions (T, 4), scalar-last.

    The demonstration is made sign-continuous first (q and -q are the same orientation).
    The angular velocity is omega = 2 (dq/dt * conj(q)).xyz with dq/dt and d(omega)/dt from
    Savitzky-Golay differentiation (derivative_window samples; 0 or 1: central differences).
    """
    times = as_finite_array(times_s, "times_s", ndim=1)
    quats = as_finite_array(quaternions, "quaternions", ndim=2)
    if quats.shape != (times.shape[0], 4):
        raise LearningError(f"quaternions must have shape ({times.shape[0]}, 4), got {quats.shape}")
    norms = np.linalg.norm(quats, axis=1)
    if np.any(np.abs(norms - 1.0) > 1e-3):
        raise LearningError("quaternions must have unit norm (|q| - 1 > 1e-3 found)")
    quats = sign_continuous(quats / norms[:, None])
    n_samples = times.shape[0]
    dt = float((times[-1] - times[0]) / (n_samples - 1))
    if np.ptp(np.diff(times)) > 1e-3 * dt:
        raise LearningError("fit_quaternion_dmp needs uniformly spaced times_s")
    tau = dt * (n_samples - 1)
    alpha_z = canonical_alpha() if alpha_z is None else float(alpha_z)
    window = resolve_window(n_samples, derivative_window)
    # omega = 2 (dq/dt * conj(q)).xyz, world frame; derivatives by Savitzky-Golay
    if window:
        dquats = savgol_first(quats, window, dt)
        omega = 2.0 * quaternion_multiply(dquats, quaternion_conjugate(quats))[:, :3]
        domega = savgol_first(omega, window, dt)
    else:
        dquats = np.gradient(quats, dt, axis=0)
        omega = 2.0 * quaternion_multiply(dquats, quaternion_conjugate(quats))[:, :3]
        domega = np.gradient(omega, dt, axis=0)
    eta = tau * omega
    deta = tau * domega
    error = 2.0 * quaternion_log(quaternion_multiply(quats[-1], quaternion_conjugate(quats)))
    beta = alpha / 4.0
    f_target = tau * deta - alpha * (beta * error - eta)
    basis, psi = basis_on_grid(n_samples, dt, tau, n_kernels, alpha_z)
    weights = fit_forcing_weights(basis, psi, f_target, method)
    return QuaternionDMP(weights=weights, start=quats[0].copy(), goal=quats[-1].copy(),
                         duration_s=tau, alpha=alpha, alpha_z=alpha_z)


@dataclass
class PerComponentQuaternionDMP:
    """The thesis' orientation encoding: a 4-D DMP on (qx, qy, qz, qw), output normalised."""
    dmp: DMP

    def rollout(self, dt_s: float, duration_s: float | None = None, start=None,
                goal=None) -> tuple[np.ndarray, np.ndarray]:
        """Returns (times (T,), unit quaternions (T, 4))."""
        trajectory = self.dmp.rollout(dt_s, duration_s=duration_s, start=start, goal=goal)
        quats = trajectory.positions
        return trajectory.times, quats / np.linalg.norm(quats, axis=1, keepdims=True)


def fit_per_component_quaternion_dmp(times_s, quaternions, n_kernels: int,
                                     **fit_options) -> PerComponentQuaternionDMP:
    """Fit the thesis' per-component orientation DMP (scaling 'auto' per component)."""
    quats = as_finite_array(quaternions, "quaternions", ndim=2)
    if quats.shape[1] != 4:
        raise LearningError(f"quaternions must have shape (T, 4), got {quats.shape}")
    return PerComponentQuaternionDMP(fit_dmp(times_s, quats, n_kernels, **fit_options))


def _unit(value, name: str) -> np.ndarray:
    q = as_finite_array(value, name).reshape(-1)
    if q.shape != (4,):
        raise LearningError(f"{name} must be a quaternion (x, y, z, w), got shape {q.shape}")
    norm = np.linalg.norm(q)
    if abs(norm - 1.0) > 1e-3:
        raise LearningError(f"{name} must have unit norm, got |q| = {norm:.6f}")
    return q / norm
