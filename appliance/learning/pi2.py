"""PI2 (thesis Algorithm 1, LEARNING.md 3) and its episodic variant, with ask/tell.

Per update: K rollouts with w + eps_k (eps_k constant over the rollout), then for every step i
and rollout k the cost-to-go

    S_ik = phi_k + sum_{j>=i} q_jk + 1/2 sum_{j>=i} (w + M_j eps_k)^T R (w + M_j eps_k),
    M_j  = R^-1 g_j g_j^T / (g_j^T R^-1 g_j),

probabilities P_ik = exp(-c (S_ik - min_k) / (max_k - min_k)) normalised over k (lambda
eliminated with c, eq. 3.10; uniform where all costs are equal), per-step corrections
dw_i = sum_k P_ik M_i eps_k, and the per-kernel average with the (N_t - i) time weighting

    dw[n] = sum_i (N_t - i) psi_n(t_i) dw_i[n] / sum_i (N_t - i) psi_n(t_i).

g_j is the DMP's forcing basis at step j. The projection is never formed as an (N, N) matrix
per step: M_j eps = R^-1 g_j a_j with a_j = g_j^T eps / (g_j^T R^-1 g_j), and the control cost
term is w^T R w + 2 a_j g_j^T w + a_j^2 g_j^T R^-1 g_j in closed form.
Exploration is restricted to the dimensions the `Exploration` explores (planing: the force
DMP only); the others get zero noise and hence zero correction.
"""
from __future__ import annotations

import numpy as np

from .ask_tell import BatchAskTell, softmax_over_rollouts
from .dmp import DMP
from .forcing_term import basis_on_grid
from .errors import LearningError
from .exploration import Exploration

DEFAULT_C = 12.0


class PI2(BatchAskTell):
    """PI2 on the weights of a DMP rolled out at dt_s (per-step cost version).

    control_precision: R (N, N), identity by default (use `structured_precision(N)` with
    structured noise); control_cost_weight scales the 1/2 (w + M eps)^T R (w + M eps) term
    (0 disables it). n_rollouts: K per update. c: the eq. 3.10 sharpness (thesis: 12).
    """

    def __init__(self, dmp: DMP, dt_s: float, exploration: Exploration, n_rollouts: int = 10,
                 c: float = DEFAULT_C, control_precision: np.ndarray | None = None,
                 control_cost_weight: float = 0.0, evaluate_noiseless: bool = True,
                 duration_s: float | None = None, n_steps: int | None = None):
        self.dmp = dmp
        self.dt_s = float(dt_s)
        self.duration_s = dmp.duration_s if duration_s is None else float(duration_s)
        steps = int(round(self.duration_s / self.dt_s)) + 1 if n_steps is None else int(n_steps)
        basis, activations = basis_on_grid(steps, self.dt_s, self.duration_s, dmp.n_kernels, dmp.alpha_z)
        super().__init__(dmp.weights, exploration, n_rollouts, steps, evaluate_noiseless)
        n = dmp.n_kernels
        precision = np.eye(n) if control_precision is None else np.asarray(control_precision, dtype=float)
        if precision.shape != (n, n):
            raise LearningError(f"control_precision must be ({n}, {n}), got {precision.shape}")
        self.c = float(c)
        self.control_cost_weight = float(control_cost_weight)
        self.control_precision = precision
        self._basis = basis
        self._activations = activations
        self._inverse_basis = basis @ np.linalg.inv(precision)          # rows R^-1 g_j
        self._projection_norm = np.sum(basis * self._inverse_basis, axis=1)  # g_j^T R^-1 g_j
        remaining = (steps - np.arange(steps)).astype(float)            # N_t - i
        self._time_weights = remaining[:, None] * activations            # (T, N)
        self._time_weights /= self._time_weights.sum(axis=0)

    def compute_update(self, noise: np.ndarray, terminal_costs: np.ndarray,
                       step_costs: np.ndarray | None) -> np.ndarray:
        """dw (D, N) from noise (K, D, N), terminal costs (K,), step costs (K, T) or None."""
        n_steps = self._basis.shape[0]
        # a[t, k, d] = g_t^T eps_kd / (g_t^T R^-1 g_t)
        a = np.einsum("tn,kdn->tkd", self._basis, noise) / self._projection_norm[:, None, None]
        cost_to_go = np.broadcast_to(terminal_costs, (n_steps, len(terminal_costs))).copy()
        if step_costs is not None:
            cost_to_go += np.cumsum(step_costs[:, ::-1], axis=1)[:, ::-1].T
        if self.control_cost_weight:
            w = self.weights
            w_rw = np.einsum("dn,nm,dm->", w, self.control_precision, w)
            g_w = self._basis @ w.T                                       # (T, D)
            per_step = (w_rw + 2 * np.einsum("tkd,td->tk", a, g_w)
                        + np.einsum("tkd,t->tk", a ** 2, self._projection_norm))
            cost_to_go += 0.5 * self.control_cost_weight * np.cumsum(per_step[::-1], axis=0)[::-1]
        probabilities = softmax_over_rollouts(cost_to_go, self.c)        # (T, K)
        # dw_i[d, n] = sum_k P_ik a_ikd (R^-1 g_i)[n]
        per_step_correction = np.einsum("tk,tkd->td", probabilities, a)
        return np.einsum("td,tn,tn->dn", per_step_correction, self._inverse_basis, self._time_weights)

    def to_dict(self) -> dict:
        """JSON-serialisable state (resume with PI2.from_dict)."""
        state = self.state_dict()
        state.update({"method": "pi2", "dmp": self.dmp.to_dict(), "dt_s": self.dt_s,
                      "duration_s": self.duration_s, "c": self.c,
                      "control_precision": self.control_precision.tolist(),
                      "control_cost_weight": self.control_cost_weight})
        return state

    @classmethod
    def from_dict(cls, data: dict) -> "PI2":
        if data.get("method") != "pi2":
            raise LearningError(f"state is not a PI2 state (method {data.get('method')!r})")
        dmp = DMP.from_dict(data["dmp"]).with_weights(np.asarray(data["weights"]))
        optimiser = cls(dmp, data["dt_s"], Exploration.from_dict(data["exploration"]),
                        n_rollouts=data["n_rollouts"], c=data["c"],
                        control_precision=np.asarray(data["control_precision"]),
                        control_cost_weight=data["control_cost_weight"],
                        evaluate_noiseless=data["evaluate_noiseless"],
                        duration_s=data["duration_s"], n_steps=data["n_steps"])
        optimiser.load_state(data)
        return optimiser


class EpisodicPI2(BatchAskTell):
    """Episodic PI2 (PI^BB-style): one cost per rollout (terminal + sum of step costs),
    P_k = exp(-c (S_k - min) / (max - min)) normalised, w <- w + sum_k P_k eps_k."""

    def __init__(self, weights: np.ndarray, exploration: Exploration, n_rollouts: int = 10,
                 c: float = DEFAULT_C, evaluate_noiseless: bool = True):
        super().__init__(weights, exploration, n_rollouts, None, evaluate_noiseless)
        self.c = float(c)

    def compute_update(self, noise: np.ndarray, terminal_costs: np.ndarray,
                       step_costs: np.ndarray | None) -> np.ndarray:
        totals = terminal_costs if step_costs is None else terminal_costs + step_costs.sum(axis=1)
        probabilities = softmax_over_rollouts(totals, self.c)
        return np.einsum("k,kdn->dn", probabilities, noise)

    def to_dict(self) -> dict:
        state = self.state_dict()
        state.update({"method": "episodic_pi2", "c": self.c})
        return state

    @classmethod
    def from_dict(cls, data: dict) -> "EpisodicPI2":
        if data.get("method") != "episodic_pi2":
            raise LearningError(f"state is not an episodic PI2 state (method {data.get('method')!r})")
        optimiser = cls(np.asarray(data["weights"]), Exploration.from_dict(data["exploration"]),
                        n_rollouts=data["n_rollouts"], c=data["c"],
                        evaluate_noiseless=data["evaluate_noiseless"])
        optimiser.load_state(data)
        return optimiser
