"""`appliance ft`: read the ATI force/torque sensor on its own and print wrenches.

Wrenches are in the sensor frame: fx, fy, fz in N and tx, ty, tz in Nm;
``time`` is the host monotonic clock in seconds. With --json every stdout line
is one sample object and the device info goes to stderr (as JSON), so stdout
stays one record per line. Exit codes: 0 ok, 2 nothing answers (timeout,
no server) or a user mistake (bad option, refused interface), 1 any other
sensor error (link failure, protocol violation).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from drivers.ati import netcanoem_codec
from drivers.ati.bus import SOCKETCAND_DEFAULT_PORT
from drivers.ati.connect import PROTOCOLS, FtConnection, open_sensor
from drivers.ati.errors import FtConfigError, FtError, FtTimeoutError
from drivers.ati.mini45 import DEFAULT_CALIBRATION, MINI45_CALIBRATIONS
from drivers.ati.rdt_codec import RDT_PORT
from drivers.ati.sensor import DeviceInfo, FtSample, FtSensor
EXIT_OK, EXIT_ERROR, EXIT_NO_ANSWER, EXIT_USAGE = 0, 1, 2, 2


def _int_auto_base(text: str) -> int:
    try:
        return int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer (use 32 or 0x20)") from None


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "ft", help="read the ATI force/torque sensor and print wrenches",
        description="Read the ATI F/T sensor (NETCANOEM or Net F/T over CAN, Net F/T RDT over UDP), "
                    "print its device info, then wrenches (N, Nm, sensor frame).")
    _add_arguments(parser)
    return parser


def _add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--interface", default="socketcand",
                        help="python-can interface: socketcand, socketcan, pcan, kvaser, virtual... (CAN protocols)")
    parser.add_argument("--channel", default="can0", help="CAN channel (socketcand: the bus name the server serves)")
    parser.add_argument("--host", default="127.0.0.1", help="socketcand server or Net F/T box address")
    parser.add_argument("--port", type=int, default=None,
                        help=f"socketcand TCP port (default {SOCKETCAND_DEFAULT_PORT}) or RDT UDP port (default {RDT_PORT})")
    parser.add_argument("--protocol", choices=PROTOCOLS, default="netcanoem")
    parser.add_argument("--base-id", type=_int_auto_base, default=0x20, help="CAN base id (default 0x20)")
    parser.add_argument("--bitrate", type=int, default=1_000_000, help="CAN bit/s for adapters that take one")
    parser.add_argument("--samples", type=int, default=10, help="number of wrenches to print")
    parser.add_argument("--rate-hz", type=float, default=100.0, help="read rate")
    parser.add_argument("--tare", type=int, default=0, metavar="N",
                        help="tare over N samples first (sensor unloaded); 0 = no tare")
    parser.add_argument("--timeout-s", type=float, default=0.5, help="how long to wait for an answer")
    parser.add_argument("--counts-per-force", type=float, default=None,
                        help="RDT / Net F/T CAN: counts per N (RDT default 1e6, Net F/T CAN default 100, unconfirmed)")
    parser.add_argument("--counts-per-torque", type=float, default=None,
                        help="RDT / Net F/T CAN: counts per Nm (RDT default 1e6, Net F/T CAN default 1000, unconfirmed)")
    parser.add_argument("--calibration", choices=sorted(MINI45_CALIBRATIONS), default=DEFAULT_CALIBRATION,
                        help=f"the sensor's calibration, for saturation (default {DEFAULT_CALIBRATION})")
    parser.add_argument("--json", action="store_true", help="one JSON object per line")


def _open_sensor(args: argparse.Namespace) -> FtSensor:
    return open_sensor(FtConnection(
        protocol=args.protocol, interface=args.interface, channel=args.channel, host=args.host, port=args.port,
        base_id=args.base_id, bitrate=args.bitrate, timeout_s=args.timeout_s,
        counts_per_force=args.counts_per_force, counts_per_torque=args.counts_per_torque,
        calibration=args.calibration,
    ))


def _status_notes(protocol: str, status: int) -> tuple[list[str], list[str]]:
    if protocol != "netcanoem":
        return ([f"STATUS_0x{status:X}"] if status else []), []
    return netcanoem_codec.status_errors(status), netcanoem_codec.status_warnings(status)


def _print_info(info: DeviceInfo, as_json: bool) -> None:
    if as_json:
        print(json.dumps({"device": info.as_dict()}), file=sys.stderr)
        return
    print(f"device    {info.protocol}  serial {info.serial}  firmware {info.firmware}")
    print(f"units     force {info.force_unit} ({info.counts_per_force:g} counts/unit)  "
          f"torque {info.torque_unit} ({info.counts_per_torque:g} counts/unit)")
    if info.calibration_matrix is not None:
        print("calibration matrix (rows Fx..Tz, columns SG0..SG5):")
        for row in info.calibration_matrix:
            print("   " + " ".join(f"{v:12.5g}" for v in row))
    print(f"{'time_s':>14} {'fx_N':>9} {'fy_N':>9} {'fz_N':>9} {'tx_Nm':>9} {'ty_Nm':>9} {'tz_Nm':>9}  status")


def _print_sample(protocol: str, sample: FtSample, as_json: bool) -> None:
    errors, warnings = _status_notes(protocol, sample.status)
    fx, fy, fz, tx, ty, tz = (float(v) for v in sample.wrench)
    if as_json:
        print(json.dumps({"time": sample.t_host_s, "fx": fx, "fy": fy, "fz": fz, "tx": tx, "ty": ty, "tz": tz,
                          "status": sample.status, "saturated": sample.saturated, "counter": sample.counter,
                          "errors": errors, "warnings": warnings}), flush=True)
        return
    notes = " ".join(errors + warnings + (["SATURATED"] if sample.saturated else []))
    print(f"{sample.t_host_s:14.4f} {fx:9.3f} {fy:9.3f} {fz:9.3f} {tx:9.4f} {ty:9.4f} {tz:9.4f}  "
          f"0x{sample.status:04X} {notes}".rstrip(), flush=True)


def run(args: argparse.Namespace) -> int:
    """Connect, print the device info and `args.samples` wrenches; returns the exit code."""
    if args.samples < 0 or args.rate_hz <= 0 or args.timeout_s <= 0 or args.tare < 0:
        print("appliance ft: error: --samples and --tare must be >= 0, --rate-hz and --timeout-s > 0", file=sys.stderr)
        return EXIT_USAGE
    try:
        sensor = _open_sensor(args)
    except FtTimeoutError as exc:
        print(f"appliance ft: error: nothing answers: {exc}", file=sys.stderr)
        return EXIT_NO_ANSWER
    except FtConfigError as exc:
        print(f"appliance ft: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except FtError as exc:
        print(f"appliance ft: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    try:
        with sensor:
            info = sensor.connect()
            _print_info(info, args.json)
            if args.tare:
                sensor.tare(args.tare, timeout_s=args.timeout_s)
            period = 1.0 / args.rate_hz
            next_t = time.monotonic()
            for _ in range(args.samples):
                _print_sample(info.protocol, sensor.read(args.timeout_s), args.json)
                next_t += period
                time.sleep(max(next_t - time.monotonic(), 0.0))
    except FtTimeoutError as exc:
        print(f"appliance ft: error: nothing answers: {exc}", file=sys.stderr)
        return EXIT_NO_ANSWER
    except FtError as exc:
        print(f"appliance ft: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except BrokenPipeError:
        sys.stderr.close()  # output piped into e.g. `head`: not an error
    except KeyboardInterrupt:
        return 130
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry (`python -m appliance.commands.ft ...`)."""
    parser = argparse.ArgumentParser(prog="appliance ft", description="Read the ATI force/torque sensor.")
    _add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
