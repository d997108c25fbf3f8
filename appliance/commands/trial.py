"""``appliance trial``: incremental, active, transfer and domain-randomisation trials on the
ball-in-a-cup and basketball tasks in MuJoCo (thesis chapters 5 and 6).

    appliance trial incremental|active|transfer|dr --task ball-in-a-cup|basketball
        [--env N] [--source-env N --target-env M] [--target simulation|emulator|operator]
        [--seed S] [--start L] [--budget K] [--replications R] [--repeats N] [--runs N]
        [--updates N] [--target-samples N] [--range MIN MAX] [--criterion C] [--new] [--data-dir DIR]

Every rollout and database entry is stored in the session store as it happens; progress
goes to stderr, the report's path (JSON; SVG/PNG figures beside it) to stdout. Killed or
interrupted, the same command resumes the trial where it stopped (--new starts a fresh
one). A transfer trial's target rollouts run in MuJoCo in this process (--target simulation),
or on the robot over FRI through the checked motions (appliance/trials/robot_rollout.py):
--target emulator runs them on the lockstep emulator, which scores the ball's flight (the
emulator's task scene, sim/task_emulation.py); --target operator runs each one on the
configured robot (the move to its start, then the rollout) after the operator presses
Enter, then the operator types the outcome (y, or n with the miss distance in cm). A
rollout the safety limits refuse is a failed rollout, the refusal said; nothing moves.
"""
from __future__ import annotations

import argparse
import copy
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
    parser.add_argument("--target", choices=("simulation", "emulator", "operator"), default=None,
                        help="transfer: target rollouts in MuJoCo (default), on the emulator over FRI (scored by "
                             "it), or on the robot over FRI, each confirmed and judged by the operator")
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
    target = getattr(settings, "target", "simulation")
    if target == "simulation":
        outcome = run_trial(data_dir, args.kind, settings, new=args.new, progress=_say)
    else:
        outcome = _run_on_robot(args, settings, data_dir, target)
    if outcome.status != "complete":
        return 1
    print(outcome.report_path)
    return 0


def _say(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _run_on_robot(args, settings, data_dir, target: str):
    """The target rollouts on the robot: the lockstep emulator (its clock held, so the trial
    is reproducible) unless a KRC is configured."""
    from appliance.service import Appliance
    from appliance.trials.robot_rollout import RobotRollouts, limits_refusal

    config = copy.deepcopy(args.app_config)
    if config.robot.hardware == "emulator":
        config.emulator.scene = settings.task  # the bare arm with the task's ball (sim/task_emulation.py)
    refusal = limits_refusal(settings.task, config.limits)
    if refusal:
        _say(f"warning: {refusal}")
    with Appliance(config, data_dir, lockstep=True, hold_clock=True) as app:
        app.set_mode("hold")
        app.wait_connected(30.0)
        prompt = _operator_prompt(data_dir)

        def bind(context):
            if target == "emulator":
                return RobotRollouts(app, "emulator", say=_say)
            return RobotRollouts(app, "operator", confirm=_confirm(context), ask=prompt(context), say=_say)
        return run_trial(data_dir, args.kind, settings, new=args.new, progress=_say, operator=bind)


def _confirm(context):
    def confirm(request: RolloutRequest, seq: int, phase: str) -> None:
        print(f"target rollout {seq + 1} ({phase}): {request.task} at {request.parameter} cm - press Enter and "
              "the robot moves to its start and runs it", file=sys.stderr, flush=True)
        if not sys.stdin.readline():
            raise UserError(f"no more input: trial {context.trial.id} waits at rollout {seq + 1}; "
                            "run the same command again to resume")
    return confirm


def _operator_prompt(data_dir):
    def bind(context):
        def ask(request: RolloutRequest, seq: int, phase: str):
            print(f"target rollout {seq + 1} ({phase}): {request.task} at {request.parameter} cm - the robot ran it: "
                  f"enter the outcome: {EXPECTED}", file=sys.stderr, flush=True)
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
