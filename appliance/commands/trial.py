"""``appliance trial``: incremental, active, transfer and domain-randomisation trials on the
ball-in-a-cup and basketball tasks in MuJoCo (thesis chapters 5 and 6).

    appliance trial incremental|active|transfer|dr --task ball-in-a-cup|basketball
        [--env N] [--source-env N --target-env M] [--target simulation|operator]
        [--seed S] [--start L] [--budget K] [--replications R] [--repeats N] [--runs N]
        [--updates N] [--target-samples N] [--range MIN MAX] [--criterion C] [--new] [--data-dir DIR]

Every rollout and database entry is stored in the session store as it happens; progress
goes to stderr, the report's path (JSON; SVG/PNG figures beside it) to stdout. Killed or
interrupted, the same command resumes the trial where it stopped (--new starts a fresh
one). With --target operator, each target rollout of a transfer trial waits for the
operator: run it on the robot, then type the outcome (y, or n with the miss distance in cm).
"""
from __future__ import annotations

import argparse
import sys

from appliance.config import resolve_data_dir
from appliance.errors import UserError
from appliance.store import SessionStore
from appliance.trials.operator_outcome import EXPECTED, parse_outcome, record_outcome
from appliance.trials.skill_tasks import TASK_NAMES, RolloutRequest
from appliance.trials.trial_session import KINDS, make_settings, run_trial

NAME = "trial"


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(NAME, help="run a transfer-learning trial (ball-in-a-cup, basketball)",
                                   description=__doc__.split("\n\n")[0])
    parser.add_argument("kind", choices=sorted(KINDS), help="incremental (Alg. 3), active (Alg. 4), transfer (Alg. 5), "
                        "dr (domain randomisation)")
    parser.add_argument("--task", required=True, choices=TASK_NAMES)
    parser.add_argument("--env", type=int, default=None, dest="environment",
                        help="environment 1-5 (air density; incremental and active trials, default 1)")
    parser.add_argument("--source-env", type=int, default=None, dest="source_environment",
                        help="transfer: where the source model is learned (default 2)")
    parser.add_argument("--target-env", type=int, default=None, dest="target_environment",
                        help="transfer: the target environment (default 1)")
    parser.add_argument("--target", choices=("simulation", "operator"), default=None,
                        help="transfer: target rollouts in MuJoCo (default) or on the robot, judged by the operator")
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument("--start", type=float, default=None, help="start task parameter in cm (default 37 / 180)")
    parser.add_argument("--budget", type=int, default=None, help="rollouts per policy search (default 100; dr 60)")
    parser.add_argument("--initial-budget", type=int, default=None, dest="initial_budget",
                        help="rollouts to optimise the imitated demonstration (default 150)")
    parser.add_argument("--replications", type=int, default=None,
                        help="rollouts per grid point when measuring generalisation (default 1; dr 3)")
    parser.add_argument("--repeats", type=int, default=None, dest="compare_repeats",
                        help="incremental: runs per exploration method in the comparison (default 10, 0 = none)")
    parser.add_argument("--compare-budget", type=int, default=None, dest="compare_budget",
                        help="incremental: rollouts per comparison run (default 50)")
    parser.add_argument("--runs", type=int, default=None, help="active: seeds per selection method (default 5)")
    parser.add_argument("--updates", type=int, default=None, help="active: task choices per run (default 25)")
    parser.add_argument("--target-samples", type=int, default=None, dest="target_samples",
                        help="transfer: target samples to add (default 2)")
    parser.add_argument("--parameters", type=float, nargs="+", default=None,
                        help="dr: task parameters to randomise at (default start -3, -1, +1 steps)")
    parser.add_argument("--range", type=float, nargs=2, default=None, metavar=("MIN", "MAX"), dest="grid_range",
                        help="the task-parameter range (cm) to learn and evaluate over (default: the whole "
                             "29-43 / 120-240 cm)")
    parser.add_argument("--criterion", choices=("default", "bm", "loo", "bic", "aic"), default=None,
                        help="order selection of the skill model (default: the learning core's default)")
    parser.add_argument("--new", action="store_true", help="start a new trial even if an unfinished one matches")
    return parser


_OPTIONS = ("task", "environment", "source_environment", "target_environment", "target", "seed", "start", "budget",
            "initial_budget", "replications", "compare_repeats", "compare_budget", "runs", "updates",
            "target_samples", "parameters", "criterion")


def run(args: argparse.Namespace) -> int:
    options = {name: getattr(args, name) for name in _OPTIONS}
    if options["parameters"] is not None:
        options["parameters"] = tuple(options["parameters"])
    options["grid_range"] = args.grid_range
    settings = make_settings(args.kind, **options)
    data_dir = resolve_data_dir(args.data_dir)
    outcome = run_trial(data_dir, args.kind, settings, new=args.new, progress=_say,
                        operator=_operator_prompt(data_dir) if getattr(settings, "target", "") == "operator" else None)
    if outcome.status != "complete":
        return 1
    print(outcome.report_path)
    return 0


def _say(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _operator_prompt(data_dir):
    def bind(context):
        def ask(request: RolloutRequest, seq: int, phase: str):
            print(f"target rollout {seq + 1} ({phase}): {request.task} at {request.parameter} cm - run it on the "
                  f"robot, then enter the outcome: {EXPECTED}", file=sys.stderr, flush=True)
            while True:
                line = sys.stdin.readline()
                if not line:
                    raise UserError(f"no more input: trial {context.trial.id} waits at rollout {seq + 1}; "
                                    "run the same command again to resume")
                try:
                    result = parse_outcome(line, request.task)
                except UserError as error:
                    print(f"  refused: {error}", file=sys.stderr, flush=True)
                    continue
                with SessionStore(data_dir) as store:
                    record_outcome(store, context.trial.session_id, context.trial.id, seq, result)
                return result
        return ask
    return bind
