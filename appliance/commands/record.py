"""`appliance record`: record one kinesthetic demonstration.

Puts the arm in teach mode (gravity compensation), records every stream for
``--duration`` seconds (or, with ``--demonstrator scripted`` in the emulator,
while the virtual demonstrator planes a stroke) and prints the path of the
episode file. With no robot configured the emulator is started for the
duration (lockstep with the scripted demonstrator, so it runs faster than
real time over the very same FRI and CAN path).
"""
from __future__ import annotations

import argparse
import math
import sys
import time

from appliance import emulation
from appliance.config import resolve_data_dir
from appliance.errors import UserError


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("record", help="record a kinesthetic demonstration (teach mode) and print its file")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="seconds to record (manual demonstration)")
    p.add_argument("--task", default="planing", help="task name stored with the episode (default planing)")
    p.add_argument("--name", default="", help="a name for the episode")
    p.add_argument("--board", default="A", help="board preset or label (default A)")
    p.add_argument("--demonstrator", choices=("scripted",), default=None,
                   help="emulator only: the virtual demonstrator guides the arm instead of a person")
    p.add_argument("--seed", type=int, default=0, help="the scripted demonstrator's variability seed")


def run(args: argparse.Namespace) -> int:
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise UserError(f"--duration must be a positive number of seconds, got {args.duration}")
    if args.demonstrator is None and args.duration is None:
        raise UserError("give --duration S (seconds, > 0) for a manual demonstration, or --demonstrator scripted")
    config = args.app_config
    if args.demonstrator and not emulation.configured(config):
        raise UserError("--demonstrator scripted needs the emulator (robot.hardware = \"emulator\")")
    if args.demonstrator:
        from sim.planing.board import PlaningInputError, preset

        try:
            preset(args.board)  # the demonstrator planes a preset board: refused before anything starts
        except PlaningInputError as exc:
            raise UserError(f"--board: {exc}") from None
    # Imported only now: it pulls in the recorder, calibration and SciPy (seconds
    # of start-up that a refused command line should not cost).
    from appliance.service import Appliance

    data_dir = resolve_data_dir(args.data_dir)
    # the scripted demonstration holds the lockstep clock: the same seed records the same stroke
    with Appliance(config, data_dir, lockstep=bool(args.demonstrator) or None, hold_clock=bool(args.demonstrator)) as app:
        app.set_mode("hold")
        app.wait_connected()
        if app.client.status().ft_connected:
            app.tare()  # at rest, tool free: offsets drift, so tare right before recording
        app.set_mode("teach")
        if args.demonstrator:
            info = app.run_scripted_demonstrator(args.board, seed=args.seed, name=args.name, task=args.task,
                                                 progress=_progress)
        else:
            app.start_recording(args.name, args.task, args.board)
            _count_down(args.duration)
            info = app.stop_recording()
        app.set_mode("hold")
    print(f"\nrecorded episode {info.episode_id}: {info.duration_s:.2f} s, peak force {info.peak_force_n:.1f} N",
          file=sys.stderr)
    print(info.path)
    return 0


def _progress(fraction: float, message: str) -> None:
    print(f"\r[{'#' * int(30 * fraction):<30}] {100 * fraction:5.1f} % {message:<40}", end="", file=sys.stderr, flush=True)


def _count_down(duration_s: float) -> None:
    start = time.monotonic()
    while (elapsed := time.monotonic() - start) < duration_s:
        _progress(elapsed / duration_s, f"recording, {duration_s - elapsed:4.1f} s left")
        time.sleep(min(0.1, max(0.0, duration_s - elapsed)))
    _progress(1.0, "done")
