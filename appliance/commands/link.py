"""``appliance link``: the FRI remote side on its own, printing link statistics.

    appliance link --listen HOST:PORT [--mode monitor|hold] [--duration S]
                   [--stats-json FILE] [--rt-priority N] [--cpu N[,N...]]

Runs the link process (SCHED_FIFO where permitted) until --duration has
passed or Ctrl-C, printing a status line every second and the statistics
at the end.
"""
from __future__ import annotations

import argparse
import json
import time

from appliance.errors import UserError
from drivers.fri.client import LinkCommandError
from drivers.fri.link import LinkConfig, LinkError
from drivers.fri.process import LinkProcess
from drivers.fri.safety import SafetyLimits
from drivers.fri.udp import parse_bind_address
from drivers.types import LinkMode

_MODES = {"monitor": LinkMode.MONITOR, "hold": LinkMode.HOLD}
_STATE_NAMES = {0: "OFF", 1: "MON", 2: "CMD"}
_QUALITY_NAMES = {0: "UNACCEPTABLE", 1: "BAD", 2: "OK", 3: "PERFECT"}


def _cpus(text: str) -> set[int]:
    try:
        return {int(c) for c in text.split(",") if c}
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected CPU numbers like 1 or 0,1, got {text!r}") from None


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "link",
        help="run the FRI remote side on its own and print link statistics",
        description="Bind the FRI port, answer the KRC every cycle and print link statistics.",
    )
    p.add_argument("--listen", type=parse_bind_address, default=None, metavar="HOST:PORT",
                   help="where to bind (default: robot.listen_host:listen_port from the config, 127.0.0.1:49938)")
    p.add_argument("--mode", choices=sorted(_MODES), default="monitor",
                   help="monitor: answer and mirror; hold: enter CMD and hold the pose (default monitor)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds (default: Ctrl-C)")
    p.add_argument("--stats-json", default=None, metavar="FILE", help="write the final statistics as JSON")
    p.add_argument("--rt-priority", type=int, default=80, metavar="N",
                   help="SCHED_FIFO priority to ask for, 0 = do not ask (default 80)")
    p.add_argument("--cpu", type=_cpus, default=None, metavar="N[,N]", help="pin the link process to these CPUs")
    p.add_argument("--quiet", action="store_true", help="no per-second status lines")


def _limits_from(app_config) -> SafetyLimits:
    """The [limits] section of appliance.toml (built-in defaults without one)."""
    limits = getattr(app_config, "limits", None)
    return limits if isinstance(limits, SafetyLimits) else SafetyLimits()


def _status_line(st) -> str:
    lat = st.stats["answer_latency_us"]
    return (
        f"cycles {st.cycles}  state {_STATE_NAMES.get(st.fri_state, st.fri_state)}"
        f"  quality {_QUALITY_NAMES.get(st.quality, st.quality)}  mode {st.mode.name.lower()}"
        f"  {'LINK LOST  ' if st.link_lost else ''}latency p50 {lat['p50']:.0f} us p99.9 {lat['p999']:.0f} us"
        f"  misses {st.stats['deadline_misses']}  dropped {st.stats['dropped_datagrams']}"
    )


def _print_summary(st) -> None:
    s = st.stats
    lat = s["answer_latency_us"]
    print("link statistics:")
    print(f"  real-time scheduling: {'SCHED_FIFO ' + str(st.rt_priority) if st.rt_granted else 'not granted'}"
          f", CPUs {','.join(map(str, st.cpu_affinity))}")
    print(f"  cycles answered:      {s['cycles']}")
    print(f"  answer latency (us):  p50 {lat['p50']:.0f}  p99 {lat['p99']:.0f}  p99.9 {lat['p999']:.0f}  max {lat['max']:.0f}")
    print(f"  deadline misses:      {s['deadline_misses']}")
    print(f"  dropped datagrams:    {s['dropped_datagrams']} (wrong size {s['malformed_size']}, wrong id {s['malformed_id']}, "
          f"foreign {s['foreign_datagrams']}, implausible {s['implausible']})")
    if s["foreign_senders"]:
        print("  foreign senders:      " + "  ".join(f"{k} {v}" for k, v in s["foreign_senders"].items()))
    if s["implausible_by_reason"]:
        print("  implausible:          " + "  ".join(f"{k} {v}" for k, v in s["implausible_by_reason"].items()))
    if st.controller:
        print(f"  controller:           {st.controller}")
    if st.hold_reason:
        print(f"  held:                 {st.hold_reason}")
    print(f"  lost measurements:    {s['lost_measurements']}  out of order {s['out_of_order']}  link losses {s['link_losses']}")
    print("  KRC quality (cycles): " + "  ".join(f"{k} {v}" for k, v in s["quality_cycles"].items()))


def run(args) -> int:
    app = getattr(args, "app_config", None)
    if args.listen is not None:
        host, port = args.listen
    elif app is not None:
        host, port = app.robot.listen_host, app.robot.listen_port
    else:
        host, port = "127.0.0.1", 49938
    if args.duration is not None and not args.duration > 0:
        raise UserError(f"--duration must be positive seconds, got {args.duration}")
    if not 0 <= args.rt_priority <= 99:
        raise UserError(f"--rt-priority must be 0..99, got {args.rt_priority}")
    try:
        config = LinkConfig(listen_host=host, listen_port=port, initial_mode=_MODES[args.mode], limits=_limits_from(app),
                            krc_host=app.robot.krc_host if app else "", krc_port=app.robot.krc_port if app else 0,
                            cycle_s=app.robot.cycle_ms / 1000.0 if app else 0.001)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    stats_file = _open_stats_json(args.stats_json)  # refused now, not after the run
    proc = LinkProcess(config, rt_priority=args.rt_priority or None, cpu_affinity=args.cpu)
    try:
        proc.start()
    except LinkError as exc:
        if stats_file is not None:
            stats_file.close()
        raise UserError(str(exc)) from None
    client = proc.client()
    bound_port = proc.address[1]
    print(f"fri link listening on {host}:{bound_port} (mode {args.mode}); Ctrl-C to stop", flush=True)
    try:
        t_end = None if args.duration is None else time.monotonic() + args.duration
        next_print = time.monotonic() + 1.0
        while t_end is None or time.monotonic() < t_end:
            time.sleep(0.05)
            if not args.quiet and time.monotonic() >= next_print:
                next_print += 1.0
                print(_status_line(client.status()), flush=True)
            if not client.status().running:
                raise UserError("the link process stopped unexpectedly")
    except KeyboardInterrupt:
        pass
    finally:
        final = client.status()
        try:
            proc.stop()
        except LinkCommandError:
            pass
    _print_summary(final)
    if stats_file is not None:
        summary = dict(final.stats, rt_granted=final.rt_granted, listen=f"{host}:{bound_port}",
                       controller=final.controller, hold_reason=final.hold_reason)
        try:
            with stats_file:
                json.dump(summary, stats_file, indent=2)
                stats_file.write("\n")
        except OSError as exc:
            raise UserError(f"cannot write --stats-json {args.stats_json}: {exc.strerror}") from None
    return 0


def _open_stats_json(path: str | None):
    if path is None:
        return None
    try:
        return open(path, "w", encoding="utf-8")
    except OSError as exc:
        raise UserError(f"cannot write --stats-json {path}: {exc.strerror}") from None
