"""The emulator's command line: ``python -m sim.emulator`` and ``appliance emulator`` (its options, the run)."""
from __future__ import annotations

import argparse
import json
import sys

from drivers.fri.udp import parse_host_port
from sim.control import DEFAULT_CONTROL_PORT, EmulatorControlError
from sim.emulator.config import DEFAULT_REMOTE, SCENES, EmulatorConfig, EmulatorError
from sim.emulator.emulator import Emulator
from sim.faults import FaultConfig, FaultConfigError
from sim.krc import KrcConfigError


def add_emulator_arguments(parser: argparse.ArgumentParser) -> None:
    """The emulator's options (shared by `python -m sim.emulator` and `appliance emulator`)."""
    parser.add_argument("--remote", type=parse_host_port, default=DEFAULT_REMOTE, metavar="HOST:PORT",
                        help="the FRI remote to send measurements to (default 127.0.0.1:49938)")
    parser.add_argument("--local-port", type=int, default=0, metavar="P",
                        help="the KRC's own UDP port on 127.0.0.1 (default: any free)")
    parser.add_argument("--cycle-ms", type=float, default=1.0, help="FRI cycle, 1..100 ms (default 1)")
    parser.add_argument("--scene", choices=SCENES, default="planing", help="MuJoCo scene (default planing; ball-in-a-cup / basketball: the bare arm with "
                        "the task's ball, cup or holder and basket, sim/task_emulation.py)")
    parser.add_argument("--env", type=int, default=1, dest="task_environment", metavar="N",
                        help="ball-in-a-cup / basketball scenes: environment 1-5, the air density of sim/tasks "
                             "(default 1)")
    parser.add_argument("--lockstep", action="store_true",
                        help="send the next measurement as soon as the command arrives (faster than real time)")
    parser.add_argument("--lockstep-timeout-ms", type=float, default=50.0,
                        help="in lockstep, send the next measurement after this long without an answer (default 50)")
    parser.add_argument("--control-port", type=int, default=DEFAULT_CONTROL_PORT, metavar="P",
                        help=f"JSON control channel on 127.0.0.1 (default {DEFAULT_CONTROL_PORT}; 0: any free; -1: off)")
    parser.add_argument("--ft-port", type=int, default=29536, metavar="P",
                        help="emulated ATI F/T sensor: socketcand server on 127.0.0.1 (default 29536; 0: any free; -1: off)")
    parser.add_argument("--black-box", action="store_true",
                        help="only what a lab has (FRI, the CAN bus, the balance's serial line): no control channel; "
                             "the board is clamped on the bench and planed by whatever touches it")
    parser.add_argument("--operator-port", type=int, default=-1, metavar="P",
                        help="black box: the lab operator's hands (hand_set, hand_state, push) on 127.0.0.1:P, for "
                             "tests that guide the arm in teach mode (0: any free; default -1: off)")
    parser.add_argument("--board", default="A", help="black box: the board preset clamped on the bench (default A)")
    parser.add_argument("--board-seed", type=int, default=0, help="black box: the board's grain seed (default 0)")
    parser.add_argument("--board-state", default=None, metavar="FILE",
                        help="black box: load the board's surface from FILE if it exists, save it after every stroke")
    parser.add_argument("--no-balance", action="store_true", help="do not serve the lab balance (MT-SICS, a pty)")
    parser.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    parser.add_argument("--stats-json", default=None, metavar="FILE", help="write the run's statistics here at exit")
    for path, what in (("msr", "measurement (KRC -> remote)"), ("cmd", "command (remote -> KRC)")):
        group = parser.add_argument_group(f"faults on the {what} path")
        group.add_argument(f"--{path}-loss-pct", type=float, default=0.0)
        group.add_argument(f"--{path}-delay-ms", type=float, default=0.0)
        group.add_argument(f"--{path}-delay-jitter-ms", type=float, default=0.0)
        group.add_argument(f"--{path}-duplicate-pct", type=float, default=0.0)
        group.add_argument(f"--{path}-reorder-pct", type=float, default=0.0)
    parser.add_argument("--fault-seed", type=int, default=0, help="seed of the fault injection (default 0)")


def config_from_args(args: argparse.Namespace) -> EmulatorConfig:
    """EmulatorConfig from parsed add_emulator_arguments options; raises EmulatorError."""

    def faults(path: str, seed: int) -> FaultConfig:
        return FaultConfig(
            loss_pct=getattr(args, f"{path}_loss_pct"),
            delay_ms=getattr(args, f"{path}_delay_ms"),
            delay_jitter_ms=getattr(args, f"{path}_delay_jitter_ms"),
            duplicate_pct=getattr(args, f"{path}_duplicate_pct"),
            reorder_pct=getattr(args, f"{path}_reorder_pct"),
            seed=seed,
        )

    try:
        config = EmulatorConfig(
            remote=tuple(args.remote),
            local_port=args.local_port,
            cycle_ms=args.cycle_ms,
            scene=args.scene,
            task_environment=getattr(args, "task_environment", 1),
            lockstep=args.lockstep,
            lockstep_timeout_s=args.lockstep_timeout_ms / 1000.0,
            control_port=None if args.control_port < 0 or args.black_box else args.control_port,
            ft_port=None if args.ft_port < 0 else args.ft_port,
            duration_s=args.duration,
            msr_faults=faults("msr", args.fault_seed),
            cmd_faults=faults("cmd", args.fault_seed + 1),
            black_box=args.black_box,
            board=args.board,
            board_seed=args.board_seed,
            board_state_path=args.board_state,
            balance=not args.no_balance,
            operator_port=None if args.operator_port < 0 else args.operator_port,
        )
    except FaultConfigError as exc:
        raise EmulatorError(str(exc)) from None
    config.krc_config()  # validates the cycle
    return config


def run_from_args(args: argparse.Namespace, out=sys.stdout) -> int:
    """Run the emulator in this process from parsed options; returns an exit code."""
    try:
        config = config_from_args(args)
        emulator = Emulator(config)
    except (EmulatorError, EmulatorControlError, KrcConfigError, ValueError) as exc:
        print(f"emulator: {exc}", file=sys.stderr)
        return 2
    with emulator:
        control = emulator.control_address
        print(
            f"emulator: KRC at {emulator.fri_address[0]}:{emulator.fri_address[1]} sending to "
            f"{config.remote[0]}:{config.remote[1]} every {config.cycle_ms:g} ms"
            f"{' (lockstep)' if config.lockstep else ''}; control channel "
            f"{f'{control[0]}:{control[1]}' if control and not config.black_box else 'off'}; F/T sensor (socketcand) "
            f"{f'{emulator.ft_address[0]}:{emulator.ft_address[1]}' if emulator.ft_address else 'off'}; Ctrl-C stops",
            file=out,
            flush=True,
        )
        if emulator.scale_device:
            print(f"emulator: lab balance (MT-SICS, 9600 8N1) on {emulator.scale_device}", file=out, flush=True)
        if config.black_box and control:
            print(f"emulator: the operator's hands on {control[0]}:{control[1]}", file=out, flush=True)
        if config.black_box:
            print(f"emulator: black box: no control channel; board {config.board} (seed {config.board_seed}) "
                  f"clamped on the bench" + (f", its surface kept in {config.board_state_path}"
                                             if config.board_state_path else ""), file=out, flush=True)
        try:
            emulator.run()
        except KeyboardInterrupt:
            pass
        stats = emulator.stats()
    print(_summary(stats), file=out, flush=True)
    if args.stats_json:
        with open(args.stats_json, "w") as f:
            json.dump(stats, f, indent=2)
    return 0


def _summary(stats: dict) -> str:
    jitter = stats["send_jitter"]
    link = stats["link"]
    parts = [
        f"cycles {stats['cycles']}",
        f"state {stats['state']}",
        f"quality {link['quality']}",
        f"answer rate {link['answer_rate']:.3f}",
        f"misses {link['miss_counter']}",
        f"malformed {stats['krc']['malformed']}",
    ]
    if jitter.get("samples"):
        parts.append(f"send jitter p99 {jitter['p99_us']:.0f} us")
    if stats["wall_time_s"]:
        parts.append(f"real-time factor {stats['sim_time_s'] / stats['wall_time_s']:.2f}")
    return "emulator: " + ", ".join(parts)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sim.emulator", description="The emulated KUKA KRC (FRI 1.0 over UDP).")
    add_emulator_arguments(parser)
    return run_from_args(parser.parse_args(argv))
