"""Starting, resuming and finishing a transfer trial of any kind (the CLI and the panel
both come through here).

A trial with exactly the same settings that has not finished is resumed (its stored
rollouts are replayed, see trial_runner.py) unless a new one is asked for. A stopped trial
stays "running" in the store, so the same command resumes it; a finished one gets its
report under <data dir>/reports/trial-<id>/.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from appliance.errors import UserError
from appliance.learning import LearningError
from appliance.trials import active_trial, dr_trial, incremental_trial, transfer_trial
from appliance.trials.skill_tasks import BatchRunner, definition, run_batch
from appliance.trials.trial_report import write_report
from appliance.trials.trial_runner import OperatorOutcome, Progress, TrialContext, TrialControl, TrialStopped
from appliance.trials.trial_store import TrialStore

KINDS = {
    incremental_trial.KIND: (incremental_trial.IncrementalSettings, incremental_trial.run),
    active_trial.KIND: (active_trial.ActiveSettings, active_trial.run),
    transfer_trial.KIND: (transfer_trial.TransferSettings, transfer_trial.run),
    dr_trial.KIND: (dr_trial.DomainRandomisationSettings, dr_trial.run),
}


def grid_from_range(kind: str, task: str, low: float, high: float) -> tuple[float, ...]:
    """The task's grid points within [low, high] cm (at least two)."""
    if kind == dr_trial.KIND:
        raise UserError("a dr trial takes task parameters, not a range")
    low, high = sorted((float(low), float(high)))
    grid = tuple(p for p in definition(task).parameter_grid if low <= p <= high)
    if len(grid) < 2:
        raise UserError(f"the range {low:g}-{high:g} cm holds fewer than two grid points of {task}")
    return grid


def make_settings(kind: str, **options):
    """Validated settings of a kind from keyword options (None means the default);
    grid_range=(low, high) in cm stands for the grid points within it."""
    if kind not in KINDS:
        raise UserError(f"unknown trial kind {kind!r}: use one of {', '.join(KINDS)}")
    if options.get("seed") is not None and int(options["seed"]) < 0:
        raise UserError(f"the seed must be a non-negative integer, got {options['seed']}")
    if options.get("grid_range") is not None:
        options["grid"] = grid_from_range(kind, options["task"], *options["grid_range"])
    options.pop("grid_range", None)
    cls = KINDS[kind][0]
    fields = set(cls.__dataclass_fields__)
    unknown = sorted(k for k, v in options.items() if v is not None and k not in fields)
    if unknown:
        raise UserError(f"a {kind} trial has no option {', '.join(unknown)}")
    return cls(**{k: v for k, v in options.items() if v is not None and k in fields}).validated()


@dataclass
class TrialOutcome:
    trial_id: int
    status: str            # "complete" or "stopped"
    resumed: bool
    report_path: Path | None
    result: dict | None
    replayed: int
    executed: int


def run_trial(data_dir: str | Path, kind: str, settings, new: bool = False, progress: Progress | None = None,
              control: TrialControl | None = None, operator: Callable[[TrialContext], OperatorOutcome] | None = None,
              listener=None, runner: BatchRunner = run_batch,
              on_start: Callable[[TrialContext], None] | None = None) -> TrialOutcome:
    """Run (or resume) a trial to its end or until `control` stops it.

    operator(context) -> the function that gets a target rollout's outcome from a person
    (transfer trials with target "operator")."""
    say = progress or (lambda message: None)
    with TrialStore(data_dir) as store:
        trial = None if new else store.find_unfinished(kind, settings.task, settings.to_dict())
        resumed = trial is not None
        if trial is None:
            trial = store.create_trial(kind, settings.task, settings.to_dict())
        context = TrialContext(store, trial, say, control, runner, None, listener)
        if operator is not None:
            context.operator = operator(context)
        stored = context.stored_rollouts
        say(f"trial {trial.id} ({kind}, {settings.task}): " + (f"resuming, {stored} rollouts stored" if resumed else "new"))
        if on_start is not None:
            on_start(context)
        try:
            result = KINDS[kind][1](context, settings)
        except TrialStopped:
            say(f"trial {trial.id} stopped after {context.rollouts_so_far} rollouts; the same command resumes it")
            return TrialOutcome(trial.id, "stopped", resumed, None, None, context.replayed, context.executed)
        except LearningError as error:   # a numerical failure of the learning core: stored rollouts stay
            raise UserError(f"trial {trial.id} stopped after {context.rollouts_so_far} rollouts: the learning core "
                            f"refused: {error}") from None
        result = {**result, "exploration_draws": context.draw_counts()}
        draws = result["exploration_draws"]["total"]
        say(f"exploration samples: {draws['drawn']} drawn, {draws['redrawn']} refused by the limits and drawn again, "
            f"{draws['spent']} run as rollouts ({draws['spent_refused']} still refused after the redraws, scored 0)")
        report = write_report(store, store.trial(trial.id), data_dir, result)
        store.finish_trial(trial.id, "complete", str(report))
        say(f"trial {trial.id} complete: {context.rollouts_so_far} rollouts ({context.replayed} replayed from the "
            f"store); report {report}")
        return TrialOutcome(trial.id, "complete", resumed, report, result, context.replayed, context.executed)
