"""``python -m sim.ati_device_cli --port P``: an emulated ATI NETCANOEM board with a constant
wrench over socketcand on 127.0.0.1, and optionally a Net F/T box speaking RDT over UDP.

Prints ``READY socketcand HOST:PORT channel NAME`` (and ``READY rdt HOST:PORT``) once
serving; stops on SIGTERM or Ctrl-C. Exit status 2 when the port cannot be bound.
"""
from __future__ import annotations

import argparse
import signal
import sys
import threading

import numpy as np

from sim.ati_device import EmulatedNetCanOem
from sim.ft_transducer import MINI45_NOISE_STD, constant_wrench
from sim.rdt_server import EmulatedNetFtRdt
from sim.socketcand_server import SocketcandServer, SocketcandServerError


def _parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m sim.ati_device_cli",
                                     description="Serve an emulated ATI NETCANOEM board over socketcand on 127.0.0.1.")
    parser.add_argument("--host", default="127.0.0.1", help="loopback address to listen on")
    parser.add_argument("--port", type=int, default=29536, help="socketcand TCP port (0 = any free port)")
    parser.add_argument("--channel", default="can0", help="CAN channel name the clients open")
    parser.add_argument("--base-id", type=lambda s: int(s, 0), default=0x20)
    parser.add_argument("--wrench", type=float, nargs=6, default=[1.5, -2.0, 10.0, 0.05, -0.02, 0.01],
                        metavar=("FX", "FY", "FZ", "TX", "TY", "TZ"), help="true wrench, N and Nm, sensor frame")
    parser.add_argument("--no-offset", action="store_true", help="zero offset and no temperature drift")
    parser.add_argument("--noise-scale", type=float, default=1.0, help="multiplies the Mini45 noise")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rdt-port", type=int, default=None, help="also serve Net F/T RDT on this UDP port (0 = free)")
    parser.add_argument("--rdt-rate-hz", type=float, default=1000.0)
    parser.add_argument("--rdt-records-per-datagram", type=int, default=4, help="buffered mode")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = _parse_args(argv)
    source = constant_wrench(args.wrench)
    extras = {"offset": np.zeros(6), "drift_per_kelvin": np.zeros(6)} if args.no_offset else {}
    device = EmulatedNetCanOem(None, source, base_id=args.base_id, seed=args.seed,
                               noise_std=MINI45_NOISE_STD * args.noise_scale, **extras)
    try:
        server = SocketcandServer(device.handle, host=args.host, port=args.port, channel=args.channel).start()
    except (SocketcandServerError, OSError) as exc:
        print(f"error: cannot serve socketcand on {args.host}:{args.port}: {exc}", file=sys.stderr)
        return 2
    print(f"READY socketcand {server.host}:{server.port} channel {args.channel}", flush=True)
    rdt = None
    if args.rdt_port is not None:
        rdt = EmulatedNetFtRdt(source, host=args.host, port=args.rdt_port, rate_hz=args.rdt_rate_hz,
                               records_per_datagram=args.rdt_records_per_datagram, seed=args.seed,
                               noise_std=MINI45_NOISE_STD * args.noise_scale, **extras).start()
        print(f"READY rdt {rdt.host}:{rdt.port}", flush=True)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    while not stop.wait(0.5):
        pass
    server.stop()
    if rdt is not None:
        rdt.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
