"""The parametric skill model pieces the trials share: the incremental learner (Algorithm 3)
over a recorded task, its exploration covariances and the baselines' covariances.

EB prior (LEARNING.md 7): Lambda = s_p (H2^T H2)^-1 per DMP dimension with s_p = 0.2 % of
the imitated weights' variance. Baselines: pre-structured noise (Lambda alone), unstructured
s I with s = 0.2 tr(Sigma_N) of the EB predictive covariance, and CMA-ES started from that s I.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from appliance.learning import (IncrementalLearner, SkillDatabase, prior_variance_fraction,
                                structured_prior_scale, unstructured_covariance)
from appliance.trials.skill_tasks import N_KERNELS, definition, demonstration_dmp
from appliance.trials.trial_runner import TrialContext

DEFAULT_CRITERION = "default"   # the learning core's default order-selection criterion


@dataclass(frozen=True)
class LearnerSettings:
    budget: int = 100                # rollouts per policy search
    criterion: str = DEFAULT_CRITERION
    max_order: int | None = None


def prior_scale(task: str) -> np.ndarray:
    d = definition(task)
    s_p = prior_variance_fraction(demonstration_dmp(task).weights)
    return structured_prior_scale(N_KERNELS, d.n_dims, s_p)


def make_learner(context: TrialContext, task: str, environment: int, database: SkillDatabase,
                 settings: LearnerSettings, phase: str, replace_within: float | None = None,
                 seed_offset: int = 0, by_operator: bool = False) -> IncrementalLearner:
    d = definition(task)
    options = {} if settings.criterion == DEFAULT_CRITERION else {"criterion": settings.criterion}
    return IncrementalLearner(context.task(task, environment, phase, by_operator), database, prior_scale(task),
                              blocks=d.blocks, weights_shape=d.weights_shape, max_order=settings.max_order,
                              max_rollouts=settings.budget, replace_within=replace_within,
                              seed=context.seed * 7 + seed_offset, **options)


def exploration_covariances(learner: IncrementalLearner, task: str, parameter: float) -> dict[str, np.ndarray]:
    """EB, UN and PN exploration covariances (N_w, N_w) at a task parameter."""
    eb = learner.exploration_covariance(parameter)
    return {"EB": eb, "UN": unstructured_covariance(eb), "PN": prior_scale(task)}


def covariance_summary(covariance: np.ndarray, n_dims: int) -> dict:
    """Per-kernel variances per DMP dimension (thesis Figure 5.14) and the trace."""
    diagonal = np.diag(covariance).reshape(n_dims, N_KERNELS)
    return {"per_kernel_variance": diagonal.tolist(), "trace": float(np.trace(covariance))}
