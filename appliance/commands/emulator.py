"""`appliance emulator`: the emulated KRC on its own, for a lab's own FRI client.

    appliance emulator --remote HOST:PORT [--cycle-ms 1] [--scene NAME] [--lockstep] [--black-box]

Options not given on the command line come from appliance.toml: the remote
from [robot] listen_host/listen_port, the cycle from robot.cycle_ms, scene,
lockstep, control_port and black_box from [emulator]. Runs until Ctrl-C (or
--duration) and prints the run's statistics. ``--black-box`` offers only what
a lab has: FRI, the F/T sensor's CAN bus (socketcand) and the lab balance's
serial line (a pseudo-terminal, printed at start); the board lies clamped on
the bench.
"""
from __future__ import annotations

import argparse

from appliance.errors import UserError
from sim.emulator import add_emulator_arguments, run_from_args


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "emulator",
        help="run the emulated KUKA KRC (FRI 1.0 over UDP) on its own",
        description="The emulated KRC: sends FRI measurements to --remote every cycle (or in lockstep), "
        "executes the commands in MuJoCo, grades link quality, runs the MON/CMD state machine.",
    )
    add_emulator_arguments(parser)
    parser.set_defaults(remote=None, cycle_ms=None, scene=None, control_port=None)
    return parser


def run(args: argparse.Namespace) -> int:
    config = getattr(args, "app_config", None)
    if args.remote is None:
        args.remote = (config.robot.listen_host, config.robot.listen_port) if config else ("127.0.0.1", 49938)
    if args.cycle_ms is None:
        args.cycle_ms = config.robot.cycle_ms if config else 1.0
    elif not 1.0 <= args.cycle_ms <= 100.0:
        raise UserError(f"--cycle-ms must be 1..100 ms (FRI's cycle range), got {args.cycle_ms:g}")
    if args.scene is None:
        args.scene = config.emulator.scene if config else "planing"
    if args.control_port is None:
        args.control_port = config.emulator.control_port if config else 0
    args.lockstep = args.lockstep or bool(config and config.emulator.lockstep)
    args.black_box = args.black_box or bool(config and config.emulator.black_box)
    return run_from_args(args)
