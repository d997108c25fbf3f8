"""``appliance improve``: a supervised planing improvement session from the command line.

    appliance improve [--demo ID] --board A [--auto-scale] [--strokes-ip 30] [--strokes-exp K]
                      [--strokes-up 10] [--seed N] [--simulated] [--new] [--data-dir DIR]

Imitates the demonstration (episode ID of the store; with --simulated and no
--demo, a simulated demonstration of the board's typical stroke), then runs
IP, EXP1, UP1, EXP2, UP2. After each stroke it asks for the chips weight on
stdin (refused entries are asked again), or takes the scale's reading with
--auto-scale. Progress goes to stderr; the report's path to stdout. Killed or
interrupted, the same command resumes the unfinished session at its exact
stroke (--new starts a fresh one instead).
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from appliance.config import resolve_data_dir
from appliance.errors import UserError
from appliance.store import SessionStore
from appliance.trials.planing_session import (PendingStroke, PlaningSession, SessionSettings,
                                              find_unfinished_session, run_session, scale_weight_source)
from appliance.trials.report import format_row
from appliance.trials.stroke_runner import SimulatedStrokeRunner, StrokeOutcome, simulated_demonstration
from appliance.trials.weights import EXPECTED

NAME = "improve"
DEFAULT_STROKES_EXP = 10


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(NAME, help="improve a planing stroke with PI2 (supervised session)",
                                   description=__doc__.split("\n\n")[0])
    parser.add_argument("--demo", type=int, default=None, metavar="ID", help="demonstration episode id in the store")
    parser.add_argument("--board", required=True, help="board preset A, B, C or D")
    parser.add_argument("--auto-scale", action="store_true", help="take each stroke's chips weight from the scale")
    parser.add_argument("--strokes-ip", type=int, default=30, help="reenactments of the imitated policy (default 30)")
    parser.add_argument("--strokes-exp", type=int, default=DEFAULT_STROKES_EXP,
                        help=f"exploration strokes per PI2 round, K (default {DEFAULT_STROKES_EXP})")
    parser.add_argument("--strokes-up", type=int, default=10, help="strokes per updated policy (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the exploration noise (and the simulation)")
    parser.add_argument("--simulated", action="store_true",
                        help="plane with the in-process cutting model instead of the robot (default: the emulator "
                             "over the real FRI/CAN path, lockstep; without --demo it first records a scripted one)")
    parser.add_argument("--new", action="store_true", help="start a new session even if an unfinished one matches")
    return parser


def run(args: argparse.Namespace) -> int:
    settings = SessionSettings(strokes_ip=args.strokes_ip, strokes_exp=args.strokes_exp,
                               strokes_up=args.strokes_up, seed=args.seed).validated()
    data_dir = resolve_data_dir(args.data_dir)
    source = scale_weight_source if args.auto_scale else _prompt_weight
    if args.simulated:
        with SessionStore(data_dir) as store:
            session = _open_session(store, args, settings)
            state_path = data_dir / "trials" / f"session-{session.session_id}" / "simulated_board.npz"
            runner = SimulatedStrokeRunner(session.board, seed=args.seed, state_path=state_path)
            report = run_session(session, runner, source, progress=_show_progress)
    else:
        report = _run_on_robot(args, settings, data_dir, source)
    print(format_row(report.rows[0]), file=sys.stderr)
    print(report.json_path)
    return 0


def _run_on_robot(args: argparse.Namespace, settings: SessionSettings, data_dir, source):
    """Every stroke over the real FRI/CAN path: the emulator (lockstep) unless a robot is configured."""
    from appliance.service import Appliance
    from appliance.trials.emulator_runner import EmulatorStrokeRunner

    config = args.app_config
    emulated = config.robot.hardware == "emulator"
    if not emulated:
        raise UserError("strokes on a real KRC need a lab stroke runner that this version does not have yet; "
                        "use the emulator (robot.hardware = \"emulator\") or --simulated")
    with Appliance(config, data_dir, lockstep=True) as app:
        app.set_mode("hold")
        app.wait_connected()
        app.tare()
        existing = None if args.new else find_unfinished_session(app.store, args.board, args.demo, settings,
                                                                 any_demo=args.demo is None)
        if existing is None and args.demo is None:
            print("recording a demonstration with the scripted demonstrator ...", file=sys.stderr)
            info = app.run_scripted_demonstrator(args.board, seed=args.seed,
                                                 progress=lambda f, m: _show_progress(f, f"demonstration: {m}"))
            args.demo = info.episode_id
            print(f"demonstration: episode {info.episode_id}, {info.duration_s:.1f} s, peak {info.peak_force_n:.1f} N",
                  file=sys.stderr)
        session = PlaningSession.resume(app.store, existing) if existing is not None else _open_session(app.store, args, settings)
        if existing is not None:
            print(f"resuming session {existing} (board {session.board})", file=sys.stderr)
        state_path = data_dir / "trials" / f"session-{session.session_id}" / "emulated_board.npz"
        runner = EmulatorStrokeRunner(app, session.board, seed=args.seed, state_path=str(state_path))
        return run_session(session, runner, source, progress=_show_progress)


def _open_session(store: SessionStore, args: argparse.Namespace, settings: SessionSettings) -> PlaningSession:
    existing = None if args.new else find_unfinished_session(store, args.board, args.demo, settings)
    if existing is not None:
        session = PlaningSession.resume(store, existing)
        pending = session.pending()
        where = "its end" if pending is None else f"stroke {pending.stroke_index + 1}/{session.total_strokes}"
        print(f"resuming session {existing} (board {session.board}) at {where}", file=sys.stderr)
        return session
    demo = _demonstration(store, args)
    session = PlaningSession.create(store, demo, args.board, settings, demo_episode_id=args.demo)
    rmse = session.policy.fit_rmse
    print(f"session {session.session_id}: imitated with {session.policy.n_dmps} DMPs x {settings.n_kernels} kernels, "
          f"fit RMSE position {rmse['position_m'] * 1000:.2f} mm, orientation {np.degrees(rmse['orientation_rad']):.2f} deg, "
          f"normal force {rmse['normal_force_n']:.2f} N; {session.total_strokes} strokes", file=sys.stderr)
    return session


def _demonstration(store: SessionStore, args: argparse.Namespace) -> dict:
    if args.demo is None:
        return simulated_demonstration(args.board, seed=args.seed)
    from appliance.trials.imitation import demo_arrays_from_episode
    from recorder.reader import EpisodeReadError, load_episode
    from appliance.store import StoreError

    try:
        row = store.get_episode(args.demo)
    except StoreError as error:
        raise UserError(str(error)) from None
    if row.kind != "demonstration" or row.deleted_at is not None:
        raise UserError(f"episode {args.demo} is not an available demonstration")
    try:
        return demo_arrays_from_episode(load_episode(row.path))
    except EpisodeReadError as error:
        raise UserError(str(error)) from None


def _prompt_weight(request: PendingStroke, outcome: StrokeOutcome | None, refusal: str | None) -> str:
    if refusal is not None:
        print(f"  refused: {refusal}", file=sys.stderr)
    print(f"stroke {request.stroke_index + 1} ({request.phase} {request.phase_index + 1}/{request.phase_total}): "
          "chips weight in g? ", end="" if sys.stdin.isatty() else "\n", file=sys.stderr, flush=True)
    line = sys.stdin.readline()
    if not line:
        raise UserError(f"no more input: session {request.session_id} waits at stroke {request.stroke_index + 1}; "
                        f"run the same command again to resume ({EXPECTED})")
    return line.strip()


def _show_progress(fraction: float, message: str) -> None:
    width = 30
    filled = int(round(fraction * width))
    print(f"[{'#' * filled}{'.' * (width - filled)}] {message}", file=sys.stderr, flush=True)
