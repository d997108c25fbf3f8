"""A pose-and-force skill: position and force DMP dimensions plus an orientation DMP, all on
one canonical system (same duration and alpha_z, so the closed-form phase is shared and the
dimensions stay coordinated, LEARNING.md 1 and thesis 3.4.3).

`SkillDMP.dmp` holds x, y, z (metres) followed by the force dimensions (newtons); it is the
object PI2 explores (planing: only the normal-force dimension, index 3). Orientation is a
unit-quaternion DMP by default, or the thesis' per-component encoding.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from ._validate import as_finite_array
from .canonical_system import canonical_alpha
from .dmp import DMP, fit_dmp
from .errors import LearningError
from .forcing_term import FitMethod
from .quaternion_dmp import (PerComponentQuaternionDMP, QuaternionDMP,
                             fit_per_component_quaternion_dmp, fit_quaternion_dmp)
from .transformation_system import DEFAULT_ALPHA


@dataclass(frozen=True)
class SkillTrajectory:
    """times (T,) s; positions (T, 3) m; quaternions (T, 4) xyzw; forces (T, F) N."""
    times: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray
    forces: np.ndarray


@dataclass
class SkillDMP:
    dmp: DMP
    orientation: QuaternionDMP | PerComponentQuaternionDMP
    n_forces: int

    @property
    def force_dimensions(self) -> tuple[int, ...]:
        """Indices of the force dimensions inside `dmp` (what planing explores)."""
        return tuple(range(3, 3 + self.n_forces))

    def rollout(self, dt_s: float, duration_s: float | None = None, weights=None,
                goal_position=None, goal_quaternion=None) -> SkillTrajectory:
        """Noiseless rollout; weights (3 + F, N) replace the position/force weights."""
        goal = None
        if goal_position is not None:
            goal = self.dmp.goal.copy()
            goal[:3] = as_finite_array(goal_position, "goal_position").reshape(3)
        trajectory = self.dmp.rollout(dt_s, duration_s=duration_s, goal=goal, weights=weights)
        if isinstance(self.orientation, QuaternionDMP):
            _, quats, _ = self.orientation.rollout(dt_s, duration_s=duration_s, goal=goal_quaternion,
                                                   n_steps=trajectory.times.size)
        else:
            _, quats = self.orientation.rollout(dt_s, duration_s=duration_s, goal=goal_quaternion)
        return SkillTrajectory(trajectory.times, trajectory.positions[:, :3], quats,
                               trajectory.positions[:, 3:])


def fit_skill_dmp(times_s, positions_m, quaternions_xyzw, forces_n, n_kernels: int,
                  orientation: Literal["quaternion", "per_component"] = "quaternion",
                  alpha: float = DEFAULT_ALPHA, method: FitMethod = "lwr",
                  derivative_window: int | None = None) -> SkillDMP:
    """Fit a skill to one demonstration: positions (T, 3), quaternions (T, 4), forces (T,) or
    (T, F). Position dimensions use "auto" scaling, forces "amplitude" (they start and end at
    the same value, usually 0 N)."""
    pos = as_finite_array(positions_m, "positions_m", ndim=2)
    forces = as_finite_array(forces_n, "forces_n")
    forces = forces[:, None] if forces.ndim == 1 else forces
    if pos.shape[1] != 3 or forces.ndim != 2 or forces.shape[0] != pos.shape[0]:
        raise LearningError(f"positions must be (T, 3) and forces (T, F) with the same T, got "
                            f"{pos.shape} and {forces.shape}")
    alpha_z = canonical_alpha()
    scaling = ["auto"] * 3 + ["amplitude"] * forces.shape[1]
    dmp = fit_dmp(times_s, np.hstack([pos, forces]), n_kernels, scaling=scaling, alpha=alpha,
                  alpha_z=alpha_z, method=method, derivative_window=derivative_window)
    if orientation == "quaternion":
        orient = fit_quaternion_dmp(times_s, quaternions_xyzw, n_kernels, alpha=alpha,
                                    alpha_z=alpha_z, derivative_window=derivative_window, method=method)
    elif orientation == "per_component":
        orient = fit_per_component_quaternion_dmp(times_s, quaternions_xyzw, n_kernels, alpha=alpha,
                                                  alpha_z=alpha_z, method=method)
    else:
        raise LearningError(f"orientation must be 'quaternion' or 'per_component', got {orientation!r}")
    return SkillDMP(dmp, orient, forces.shape[1])
