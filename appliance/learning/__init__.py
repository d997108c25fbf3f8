"""Learning core: DMPs, policy search, parametric skills, transfer (pure numpy/scipy).

The specification is shared/LEARNING.md sections 1-10; where the thesis prints something
wrong or ambiguous, the module docstrings say what is done instead and why.

Imitation (LEARNING.md 1)
    fit_dmp(times_s, positions, n_kernels, scaling="auto", ...) -> DMP
    DMP.rollout(dt_s, duration_s=None, start=None, goal=None, weights=None, n_steps=None)
        -> Trajectory(times, positions, velocities, accelerations); weights may be a batch
        (K, D, N) for K rollouts at once. DMP.to_dict() / DMP.from_dict().
    fit_quaternion_dmp(times_s, quaternions_xyzw, n_kernels) -> QuaternionDMP (unit norm)
    fit_per_component_quaternion_dmp(...) -> PerComponentQuaternionDMP (thesis encoding)
    fit_skill_dmp(times_s, positions_m, quaternions_xyzw, forces_n, n_kernels) -> SkillDMP
        (x, y, z + forces in SkillDMP.dmp, orientation DMP, one canonical system)
    The parts of a DMP: canonical_system (phase), forcing_term (kernel basis, weight
    regression), transformation_system (the spring-damper; fast `integrate` and the
    step-by-step `integrate_reference` it is tested against), derivatives (Savitzky-Golay).

Exploration (LEARNING.md 2)
    Exploration.structured(n_dims, n_kernels, explored, gamma, schedule, seed)
    Exploration.diagonal(imitated_weights, explored, alpha_eps, schedule, seed)
    Exploration.joint(covariance, n_dims, n_kernels, ...)   (e.g. the EB covariance)
    AdmissibleDraws(admissible, max_redraws): redraw samples a motion check refuses
        (PoWER(draws=...), power_search(draws=...), CMABaseline.ask(draws))
    ConstantSchedule, GeometricSchedule, InverseSquaredReturnSchedule
    second_difference_matrix, structured_precision, structured_covariance, diagonal_covariance

Policy search (LEARNING.md 3-4); ask() -> Rollout, tell(rollout, cost_or_return), to_dict()
    PI2(dmp, dt_s, exploration, n_rollouts=10, c=12, control_precision=None, ...)
    EpisodicPI2(weights, exploration, n_rollouts=10, c=12)
    PoWER(weights, exploration, n_best=10)           (returns >= 0)
    CMABaseline(weights, explored, sigma0, popsize)  (needs the `cma` package)
    run_via_point_study(method, seeds, n_updates)    (side-by-side comparison)

Parametric skills (LEARNING.md 5-7)
    fit_gpdmp(parameters, weights, orders, blocks=None) -> GPDMP (.predict(l))
    select_order / select_orders / fit_selected_gpdmp (criterion DEFAULT_CRITERION = "loo",
        or the thesis' "bm", "bic", "aic"; see model_selection and bench_model_selection.py)
    fit_empirical_bayes(phi, weights, prior_scale, blocks=None) -> EmpiricalBayesFit
        (.predict(phi_new) -> predictive mean, SPD covariance; .converged, .warning);
        structured_prior_scale(n_kernels, n_dims, s_p);
        unstructured_covariance(predictive_cov) (the s I baseline)

Loops over an abstract Task (rollout(weights, task_parameter) -> Outcome) (LEARNING.md 8-10)
    IncrementalLearner(task, database, prior_scale, ...).learn(l); generalisation_capability
    active_incremental_learning(learner, task, grid, learning_rate, n_iterations, ...)
    transfer_gpdmp(source_model, target_parameters, target_weights, c_y)
    incremental_transfer(source_model, target_task, walk, covariance, c_y, ...)

Statistics (Table 3.1)
    mann_whitney_less(first, second) -> p;  policy_report(label, samples) -> PolicyReport

Every bad input raises LearningError with a message naming the problem.
"""
from .active import (ActiveStep, LearningRateModel, RewardModel, active_incremental_learning, eisp_scores,
                     fit_learning_rate_model)
from .ask_tell import Rollout
from .cma_baseline import CMABaseline
from .canonical_system import canonical_alpha
from .dmp import DMP, Trajectory, fit_dmp
from .empirical_bayes import (EmpiricalBayesFit, fit_empirical_bayes, prior_variance_fraction,
                              structured_prior_scale, unstructured_covariance)
from .errors import LearningError
from .exploration import (AdmissibleDraws, ConstantSchedule, Exploration, GeometricSchedule,
                          InverseSquaredReturnSchedule, diagonal_covariance,
                          second_difference_matrix, structured_covariance, structured_precision)
from .gpdmp import GPDMP, TaskNormaliser, fit_gpdmp, polynomial_features
from .incremental import (GeneralisationReport, IncrementalLearner, SearchResult, SkillDatabase,
                          generalisation_capability, power_search)
from .model_selection import (DEFAULT_CRITERION, fit_selected_gpdmp, order_scores, select_order,
                              select_orders)
from .pi2 import PI2, EpisodicPI2
from .power import PoWER
from .quaternion_dmp import (PerComponentQuaternionDMP, QuaternionDMP,
                             fit_per_component_quaternion_dmp, fit_quaternion_dmp)
from .skill_dmp import SkillDMP, SkillTrajectory, fit_skill_dmp
from .stats import PolicyReport, mann_whitney_less, policy_report
from .tasks import Outcome, PolynomialSkillTask, Task, ViaPointTask
from .transfer import (TransferResult, TransferStep, incremental_transfer,
                       transfer_coefficients, transfer_gpdmp)
from .via_point_study import StudyResult, run_via_point_study

__all__ = [
    "ActiveStep", "LearningRateModel", "RewardModel", "active_incremental_learning",
    "eisp_scores", "fit_learning_rate_model", "Rollout", "CMABaseline", "DMP", "Trajectory",
    "canonical_alpha", "fit_dmp", "EmpiricalBayesFit", "fit_empirical_bayes",
    "prior_variance_fraction", "structured_prior_scale", "unstructured_covariance", "LearningError", "ConstantSchedule",
    "AdmissibleDraws", "Exploration", "GeometricSchedule", "InverseSquaredReturnSchedule", "diagonal_covariance",
    "second_difference_matrix", "structured_covariance", "structured_precision", "GPDMP",
    "TaskNormaliser", "fit_gpdmp", "polynomial_features", "GeneralisationReport",
    "IncrementalLearner", "SearchResult", "SkillDatabase", "generalisation_capability",
    "power_search", "DEFAULT_CRITERION", "fit_selected_gpdmp", "order_scores", "select_order", "select_orders",
    "PI2", "EpisodicPI2", "PoWER", "PerComponentQuaternionDMP", "QuaternionDMP",
    "fit_per_component_quaternion_dmp", "fit_quaternion_dmp", "PolicyReport",
    "mann_whitney_less", "policy_report", "Outcome", "PolynomialSkillTask", "Task",
    "ViaPointTask", "transfer_coefficients", "transfer_gpdmp", "incremental_transfer",
    "TransferResult", "TransferStep", "StudyResult",
    "run_via_point_study", "SkillDMP", "SkillTrajectory", "fit_skill_dmp",
]
