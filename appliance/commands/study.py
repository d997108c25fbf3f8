"""``appliance study``: the planing PI2 rounds in simulation over many seeds, batches on every core.

    appliance study --board A [--model cutting|mujoco] [--seeds 0 1 2] [--rounds 2] [--rollouts 10]
                    [--evaluations 10] [--workers N | --ray ADDRESS] [--data-dir DIR]

Each stroke planes its own copy of the board (appliance/trials/simulated_planing.py
says why the supervised session cannot), so every batch of strokes runs at once:
in-process, on a local process pool (the default with free cores; --workers N)
or on a Ray cluster (--ray local|auto|ray://head:10001; needs the [cluster]
extra). Progress (rollouts done / total, rollouts/s) goes to stderr, the report
JSON's path to stdout. The results do not depend on where the strokes ran.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

from appliance.config import resolve_data_dir
from appliance.executor import make_executor
from appliance.trials.planing_study import StudySettings, run_study
from appliance.trials.simulated_planing import MODELS

NAME = "study"


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(NAME, help="PI2 on the simulated planing stroke over seeds, on all cores or Ray",
                                   description=__doc__.split("\n\n")[0])
    parser.add_argument("--board", default="A", help="board preset A, B, C or D (default A)")
    parser.add_argument("--model", choices=MODELS, default="cutting",
                        help="cutting: the chip model alone (ms per stroke); mujoco: the arm in MuJoCo (default cutting)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="seeds to run (default 0)")
    parser.add_argument("--rounds", type=int, default=2, help="PI2 rounds (default 2)")
    parser.add_argument("--rollouts", type=int, default=10, help="exploration strokes per round, K (default 10)")
    parser.add_argument("--evaluations", type=int, default=10, help="strokes per evaluated policy (default 10)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, metavar="N",
                       help="worker processes (1: in-process; default [executor] in appliance.toml: the free cores)")
    where.add_argument("--ray", default=None, metavar="ADDRESS",
                       help='run on Ray: "local" (a private instance here), "auto", or ray://head:10001')
    return parser


def run(args: argparse.Namespace) -> int:
    from appliance.errors import UserError

    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers must be at least 1, got {args.workers}")
    settings = StudySettings(board=args.board.strip().upper(), model=args.model, seeds=tuple(args.seeds),
                             rounds=args.rounds, rollouts=args.rollouts, evaluations=args.evaluations,
                             alpha_eps=(0.40, 0.30) + (0.30,) * max(0, args.rounds - 2))
    from sim.planing import PlaningInputError, preset

    try:
        preset(settings.board)
    except PlaningInputError:
        raise UserError(f"unknown board {args.board!r}: choose a preset A, B, C or D") from None
    data_dir = resolve_data_dir(args.data_dir)
    largest_batch = max(settings.rollouts, settings.evaluations)
    with make_executor(args.app_config.executor, workers=args.workers, ray_address=args.ray,
                       batch_size=largest_batch) as executor:
        print(f"study on board {settings.board} ({settings.model}), seeds {list(settings.seeds)}: {executor.describe()}",
              file=sys.stderr, flush=True)
        report = run_study(settings, executor, progress=_ProgressPrinter())
    out = data_dir / "studies" / f"planing-{settings.board}-{time.strftime('%Y%m%d-%H%M%S')}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=1))
    for seed, row in report["seeds"].items():
        means = "  ".join(f"{k} {v:.3f} g" for k, v in row["means_g"].items())
        print(f"seed {seed}: {means}", file=sys.stderr)
    print(f"{report['rollouts']} strokes in {report['wall_s']:.1f} s ({report['rollouts_per_s']:.1f} strokes/s)",
          file=sys.stderr)
    print(out)
    return 0


class _ProgressPrinter:
    """Prints each finished rollout (rollouts done / total, rollouts/s) and each worker incident."""

    def __init__(self, every_s: float = 1.0) -> None:
        self.incidents_shown = 0
        self.every_s = every_s  # without a terminal: a line per batch end, at most one a second otherwise
        self.last_line = 0.0

    def __call__(self, stage: str, progress) -> None:
        for incident in progress.incidents[self.incidents_shown:]:
            print(f"\n  {incident.text()}", file=sys.stderr, flush=True)
        self.incidents_shown = len(progress.incidents)
        last = progress.done == progress.total
        tty = sys.stderr.isatty()
        if not (last or tty or time.monotonic() - self.last_line >= self.every_s):
            return
        self.last_line = time.monotonic()
        end = "\n" if last or not tty else "\r"
        print(f"{stage}: {progress.text()}", end=end, file=sys.stderr, flush=True)
