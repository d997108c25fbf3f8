"""`appliance serve`: the whole appliance (emulator by default) until Ctrl-C."""
from __future__ import annotations

import argparse

from appliance.config import resolve_data_dir
from appliance.service import Appliance
from ui.panel import Panel


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("serve", help="run the appliance (emulator unless a robot is configured) until Ctrl-C")
    p.add_argument("--lockstep", action="store_true", help="emulator: run faster than real time (lockstep FRI)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds (default: run until Ctrl-C)")


def run(args: argparse.Namespace) -> int:
    config = args.app_config
    data_dir = resolve_data_dir(args.data_dir)
    with Appliance(config, data_dir, lockstep=args.lockstep or None) as app:
        where = "emulator" if app.uses_emulator else f"KRC on {config.robot.listen_host}:{config.robot.listen_port}"
        print(f"appliance: robot = {where}; link listening on {app.link.address[0]}:{app.link.address[1]}; data in {data_dir}", flush=True)
        app.set_mode("hold")
        app.wait_connected()
        panel = Panel(app, host=config.panel.host, port=config.panel.port,
                      require_token=config.panel.require_token, data_dir=data_dir).start()
        try:
            print(f"appliance: KRC in CMD, robot holding; panel at {panel.url}. Ctrl-C stops.", flush=True)
            app.run_until_interrupted(duration_s=args.duration)
        finally:
            panel.stop()
    print("appliance: stopped cleanly", flush=True)
    return 0
