"""``appliance improve``: a supervised planing improvement session from the command line.

    appliance improve [--demo ID] --board A [--auto-scale] [--strokes-ip 30] [--strokes-exp K]
                      [--strokes-up 10] [--rounds 2] [--seed N] [--simulated] [--new] [--yes] [--register]
                      [--extent probe|corners|nominal] [--edge-search MM] [--data-dir DIR]

Imitates the demonstration (episode ID of the store; with --simulated and no
--demo, a simulated demonstration of the board's typical stroke), then runs
IP, EXP1, UP1, EXP2, UP2 (--rounds 1: IP, EXP1, UP1). After each stroke it asks for the chips weight on
stdin (refused entries are asked again), or takes the scale's reading with
--auto-scale. Progress goes to stderr; the report's path to stdout. Killed or
interrupted, the same command resumes the unfinished session at its exact
stroke (--new starts a fresh one instead).

On a real robot (robot.hardware = "krc") the board is registered first: the
operator clamps it, parks the plane over its middle and presses Enter (--yes:
already done); the appliance finds the surface by guarded contacts, then the
board's edges (--extent probe, the default: guarded touches, each edge within
--edge-search mm of where the board's nominal size puts it), or takes them from
two opposite corners the operator guides the plane to in teach mode (--extent
corners: Enter at each corner, also with --yes), or assumes the nominal size
(--extent nominal). The board frame is stored with the session (a resumed
session reuses it; --register registers again). Without --demo the session imitates the board's typical
stroke laid onto the registered board. With a lab balance configured ([scale]
port) each stroke's chips are weighed on it (zero the empty tray, tip the
chips in); otherwise, or when the balance gives no reading, the operator
types the weight.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from appliance.config import resolve_data_dir
from appliance.errors import UserError
from appliance.store import SessionStore
from appliance.trials.planing_session import PendingStroke, PlaningSession, SessionSettings, find_unfinished_session
from appliance.trials.session_driver import run_session, scale_weight_source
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
    parser.add_argument("--rounds", type=int, choices=(1, 2), default=2,
                        help="PI2 rounds: 2 (default) is the thesis' Table 3.1, EXP1 UP1 EXP2 UP2; 1 stops after UP1")
    parser.add_argument("--seed", type=int, default=0, help="seed of the exploration noise (and the simulation)")
    parser.add_argument("--simulated", action="store_true",
                        help="plane with the in-process cutting model instead of the robot (default: the emulator "
                             "over the real FRI/CAN path, lockstep; without --demo it first records a scripted one)")
    parser.add_argument("--new", action="store_true", help="start a new session even if an unfinished one matches")
    parser.add_argument("--yes", action="store_true",
                        help="real robot: do not ask: the board is clamped and the plane parked over it, and a force "
                             "stop in a stroke may be reset at once")
    parser.add_argument("--register", action="store_true",
                        help="real robot: register the board again even if the session has a registration")
    parser.add_argument("--extent", choices=("probe", "corners", "nominal"), default="probe",
                        help="real robot: find the board's edges by guarded touches (probe, default), from two "
                             "corners taught in teach mode (corners), or take the board's nominal size (nominal)")
    parser.add_argument("--edge-search", type=float, default=20.0, metavar="MM",
                        help="real robot, --extent probe: search each edge within MM of where the board's nominal "
                             "size, centred on the parked plane, puts it (default 20)")
    return parser


def run(args: argparse.Namespace) -> int:
    settings = SessionSettings(strokes_ip=args.strokes_ip, strokes_exp=args.strokes_exp,
                               strokes_up=args.strokes_up, rounds=args.rounds, seed=args.seed).validated()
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

    config = args.app_config
    # The appliance holds the lockstep clock: the same command and seed give the same numbers.
    with Appliance(config, data_dir, lockstep=True, hold_clock=True) as app:
        app.set_mode("hold")
        app.wait_connected()
        app.tare()
        if app.emulation is None:
            return _run_on_lab_robot(app, args, settings, source)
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
        runner = app.emulation.stroke_runner(app, session.board, args.seed, _session_dir(data_dir, session))
        return run_session(session, runner, source, progress=_show_progress)


def _session_dir(data_dir, session: PlaningSession):
    return data_dir / "trials" / f"session-{session.session_id}"


def _run_on_lab_robot(app, args: argparse.Namespace, settings: SessionSettings, source):
    """A session on a real KRC: register the board, weigh on the lab balance or ask the operator."""
    from appliance.trials.boards import board_spec
    from appliance.trials.lab_runner import LabStrokeRunner, demonstration_on_board

    config = args.app_config
    if args.auto_scale and not config.scale.port:
        raise UserError("--auto-scale on a real robot needs the lab balance: set [scale] port in appliance.toml")
    board = board_spec(args.board)
    existing = None if args.new else find_unfinished_session(app.store, args.board, args.demo, settings,
                                                             any_demo=args.demo is None)
    session = PlaningSession.resume(app.store, existing) if existing is not None else None
    frame = session.board_frame() if session is not None and not args.register else None
    if session is not None:
        print(f"resuming session {existing} (board {session.board})"
              + ("; using its board registration" if frame is not None else ""), file=sys.stderr)
    if frame is None:
        frame = _register(app, args, board)
    if session is None:
        if args.demo is None:
            print(f"no --demo: imitating the typical stroke of board {board.name} laid onto the registered board",
                  file=sys.stderr)
            tool = app.client.status().msr_cart_pos.reshape(3, 4)[:, :3]  # sole down, as registered
            demo = demonstration_on_board(frame, board.name, tool, seed=args.seed)
            session = _create_session(app.store, args, settings, demo)
        else:
            session = _open_session(app.store, args, settings)
    if session.board_frame() is None or args.register or existing is None:
        session.set_board_frame(frame)
    app.board_frame = frame
    scale = app.chip_scale()  # closed when the appliance stops
    say = lambda message: print(message, file=sys.stderr, flush=True)  # noqa: E731
    runner = LabStrokeRunner(app, frame, board.name, scale=scale, say=say,
                             confirm_reset=(lambda message: True) if args.yes else _confirm_reset)
    weights = _scale_or_prompt if scale is not None else source
    report = run_session(session, runner, weights, progress=_show_progress)
    try:
        runner.park_over_board()
        print("session done: the plane is parked over the board's middle", file=sys.stderr, flush=True)
    except UserError as exc:  # the report is written; the operator parks the plane by hand
        print(f"session done; the plane could not be parked over the board: {exc}", file=sys.stderr, flush=True)
    return report


def _register(app, args: argparse.Namespace, board):
    """Register the clamped board (``--extent``): its plane by guarded contacts, its extent by
    probing the edges, from two corners taught in teach mode, or the nominal size."""
    from appliance.trials.board_registration import RegistrationRefused

    size = f"{100 * board.length_m:.0f} x {100 * board.width_m:.0f} cm"
    if args.extent == "corners":
        if not args.yes:
            _wait_for_enter(f"clamp board {board.name} ({size}); the arm goes into teach mode: press Enter")
        app.set_mode("teach")
        app.wait_connected()
        for corner in ("near-left", "far-right"):
            while True:
                _back_to_teach(app)
                _wait_for_enter(f"guide the plane's tcp mark (the iron, on the sole) over the board's {corner} corner, "
                                "hold it still there and press Enter",
                                "no confirmation on stdin: the corners were not taught; run the command again")
                try:
                    where = app.teach_board_corner()
                except RegistrationRefused as exc:
                    print(f"register: {exc}", file=sys.stderr, flush=True)
                    continue
                print(f"register: {corner} corner at {np.round(1000 * where).astype(int).tolist()} mm",
                      file=sys.stderr, flush=True)
                break
        print("register: let go of the plane: the arm holds and touches the board", file=sys.stderr, flush=True)
    elif not args.yes:
        _wait_for_enter(f"clamp board {board.name} ({size}) and park the plane over its middle, sole down, toe along "
                        "the grain; press Enter to register it")
    return app.register_board(board.name, lambda fraction, message: print(f"register: {message}", file=sys.stderr,
                                                                          flush=True),
                              extent=args.extent, edge_search_m=args.edge_search / 1000.0)


def _back_to_teach(app) -> None:
    """Teach mode again after the link left it on its own (a lost link or implausible
    measurements make the arm hold), once the operator confirms."""
    from drivers.types import LinkMode

    if app.client.status().mode == LinkMode.TEACH:
        return
    _wait_for_enter("register: the arm left teach mode and holds where it is (the link to the robot was lost or "
                    "its measurements were implausible, e.g. the arm pulled faster than it can move): guide it "
                    "gently; press Enter to go back to teach mode",
                    "no confirmation on stdin: the corners were not taught; run the command again")
    app.set_mode("teach")
    app.wait_connected()


def _scale_or_prompt(request: PendingStroke, outcome: StrokeOutcome | None, refusal: str | None):
    """The lab balance's reading (entered by "scale"); typed by the operator when it gave none."""
    if refusal is None and outcome is not None and outcome.scale_reading_g is not None:
        return outcome.scale_reading_g, "scale"
    if refusal is None and outcome is not None and outcome.details.get("scale_refused"):
        print(f"  the balance gave no reading: {outcome.details['scale_refused']}", file=sys.stderr)
    return _prompt_weight(request, outcome, refusal)


def _confirm_reset(message: str) -> bool:
    _wait_for_enter(f"{message}: press Enter to reset the stop",
                    "no confirmation on stdin: the robot stays stopped; free the plane and run the same command "
                    "again to resume")
    return True


def _wait_for_enter(message: str, refusal: str = "no confirmation on stdin: clamp the board, park the plane over "
                                                 "it and run the command again (or give --yes)") -> None:
    print(f"{message} ", end="" if sys.stdin.isatty() else "\n", file=sys.stderr, flush=True)
    if not sys.stdin.readline():
        raise UserError(refusal)


def _open_session(store: SessionStore, args: argparse.Namespace, settings: SessionSettings) -> PlaningSession:
    existing = None if args.new else find_unfinished_session(store, args.board, args.demo, settings)
    if existing is not None:
        session = PlaningSession.resume(store, existing)
        pending = session.pending()
        where = "its end" if pending is None else f"stroke {pending.stroke_index + 1}/{session.total_strokes}"
        print(f"resuming session {existing} (board {session.board}) at {where}", file=sys.stderr)
        return session
    return _create_session(store, args, settings, _demonstration(store, args))


def _create_session(store: SessionStore, args: argparse.Namespace, settings: SessionSettings,
                    demo: dict) -> PlaningSession:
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
