"""Emulated ATI NETCANOEM board (a Mini45: SI-145-5 range by default, sim/emulator.py sets SI-580-20) on a CAN bus.

The device turns a true wrench (N, Nm, sensor frame; from ``wrench_source``,
e.g. the MuJoCo force/torque sensor) into raw strain-gauge counts:

    measured = true + offset + drift_per_kelvin * (T - T_ref) + noise
    gauges   = clip(round(G @ (measured * counts_per_unit)), int16)

with G = inverse of (calibration matrix / counts per unit), so the host's
``M @ gauges / counts_per_unit`` recovers the measured wrench. G is scaled so
that a single axis at the rated range drives its largest gauge to 80 % of
full scale: gauges saturate a little beyond the rated range (~1.25x).

Noise (1 sigma, per reading, HARDWARE.md 3): 0.02 N Fx/Fy, 0.05 N Fz,
0.5 mNm torques. Temperature: a warm-up of 2 K with a 10 min time constant
from 25 degC unless set; drift coefficients give 0.1-0.4 N per 10 min.

Run ``python -m sim.ati_device --port P`` to serve an emulated board with a
constant wrench over socketcand on 127.0.0.1 (and optionally RDT over UDP).
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
import time
from typing import Callable, Sequence

import can
import numpy as np

from drivers.ati import netcanoem_codec as codec

WrenchSource = Callable[[], np.ndarray]

MINI45_RATED_RANGE = np.array([145.0, 145.0, 290.0, 5.0, 5.0, 5.0])  # N, N, N, Nm, Nm, Nm
MINI45_NOISE_STD = np.array([0.02, 0.02, 0.05, 0.0005, 0.0005, 0.0005])  # N, Nm (1 sigma)
DEFAULT_OFFSET = np.array([2.4, -1.7, 5.2, 0.031, -0.022, 0.014])  # zero offset, N / Nm
DEFAULT_DRIFT_PER_KELVIN = np.array([0.15, -0.12, 0.30, 0.002, 0.0015, -0.001])  # N/K, Nm/K
GAUGE_FULL_SCALE_FRACTION = 0.8
INT16_MIN, INT16_MAX = -32768, 32767
TEMPERATURE_LIMITS_C = (5.0, 60.0)  # outside: temperature status bits


def mini45_gauge_response(rated_range: np.ndarray = MINI45_RATED_RANGE, seed: int = 145) -> np.ndarray:
    """G (6x6): gauge counts per unit wrench [N, Nm] of a three-beam transducer.

    Beams at 90, 210 and 330 degrees, 15 mm from the centre; gauge 2k reads
    the tangential bending of beam k (Fx, Fy, Tz), gauge 2k+1 its vertical
    bending (Fz, Tx, Ty); a few % of seeded cross-talk as in a real
    calibration. Columns scaled so each rated axis load reaches 80 % of int16.
    """
    radius = 0.015
    g = np.zeros((6, 6))
    for k, theta in enumerate(np.radians([90.0, 210.0, 330.0])):
        s, c = math.sin(theta), math.cos(theta)
        g[2 * k] = [-2 / 3 * s, 2 / 3 * c, 0.0, 0.0, 0.0, 1 / (3 * radius)]
        g[2 * k + 1] = [0.0, 0.0, 1 / 3, 2 / (3 * radius) * s, -2 / (3 * radius) * c, 0.0]
    rng = np.random.default_rng(seed)
    g += 0.03 * np.abs(g).max(axis=0) * rng.standard_normal((6, 6))
    peak = np.abs(g * rated_range).max(axis=0)
    return g * (GAUGE_FULL_SCALE_FRACTION * INT16_MAX / peak)


def calibration_from_response(gauge_response: np.ndarray, counts_per_force: int, counts_per_torque: int) -> np.ndarray:
    """The board's calibration matrix M (float32 values): counts = M @ gauges."""
    counts = np.array([counts_per_force] * 3 + [counts_per_torque] * 3, dtype=float)
    return (counts[:, None] * np.linalg.inv(gauge_response)).astype(np.float32).astype(float)


class MeasuredWrench:
    """What the transducer feels: true wrench + zero offset + thermal drift + noise (N, Nm).

    ``temperature_c`` None follows the warm-up model
    T = T_ref + warmup_kelvin * (1 - exp(-t / warmup_time_constant_s));
    set a number to hold the temperature.
    """

    def __init__(
        self,
        wrench_source: WrenchSource,
        *,
        noise_std: Sequence[float] = MINI45_NOISE_STD,
        offset: Sequence[float] = DEFAULT_OFFSET,
        drift_per_kelvin: Sequence[float] = DEFAULT_DRIFT_PER_KELVIN,
        reference_temperature_c: float = 25.0,
        warmup_kelvin: float = 2.0,
        warmup_time_constant_s: float = 600.0,
        seed: int = 0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.wrench_source = wrench_source
        self.noise_std = np.asarray(noise_std, dtype=float)
        self.offset = np.asarray(offset, dtype=float)
        self.drift_per_kelvin = np.asarray(drift_per_kelvin, dtype=float)
        self.reference_temperature_c = reference_temperature_c
        self.warmup_kelvin = warmup_kelvin
        self.warmup_time_constant_s = warmup_time_constant_s
        self.temperature_c: float | None = None
        self._rng = np.random.default_rng(seed)
        self._clock = clock
        self._t0 = clock()

    def current_temperature_c(self) -> float:
        if self.temperature_c is not None:
            return self.temperature_c
        elapsed = self._clock() - self._t0
        return self.reference_temperature_c + self.warmup_kelvin * (1.0 - math.exp(-elapsed / self.warmup_time_constant_s))

    def sample(self) -> np.ndarray:
        """One reading (6,) N / Nm in the sensor frame."""
        measured = np.asarray(self.wrench_source(), dtype=float) + self.offset
        measured += self.drift_per_kelvin * (self.current_temperature_c() - self.reference_temperature_c)
        measured += self.noise_std * self._rng.standard_normal(6)
        return measured


class EmulatedNetCanOem:
    """An ATI NETCANOEM board: answers every opcode of HARDWARE.md 2a.

    Two ways to run it: ``handle(msg)`` returns the reply frames (what a
    socketcand server or a test calls), or ``start()`` runs a reply thread on
    ``bus``. Settable at run time: ``faults`` (status bits, bit 15 is added
    automatically), ``measured.temperature_c`` (None = warm-up model),
    ``measured.wrench_source``.

    Replies to opcodes whose exact board behaviour is not documented: set
    active calibration, set base id and set baud echo the request byte; a new
    base id takes effect after reset (0xC, no reply); only calibration 0
    exists, selecting another sets BAD_ACTIVE_CALIBRATION.
    """

    def __init__(
        self,
        bus: can.BusABC | None,
        wrench_source: WrenchSource,
        *,
        base_id: int = 0x20,
        serial: str = "FT24145",
        firmware: tuple[int, int, int] = (2, 1, 307),
        calibration_matrix: np.ndarray | None = None,
        counts_per_force: int = 1_000_000,
        counts_per_torque: int = 1_000_000,
        force_unit_code: int = 2,
        torque_unit_code: int = 3,
        noise_std: Sequence[float] = MINI45_NOISE_STD,
        offset: Sequence[float] = DEFAULT_OFFSET,
        drift_per_kelvin: Sequence[float] = DEFAULT_DRIFT_PER_KELVIN,
        seed: int = 0,
        clock: Callable[[], float] = time.monotonic,
        rated_range: Sequence[float] = MINI45_RATED_RANGE,
    ) -> None:
        """rated_range (6,) N/Nm: the calibration's range (gauges saturate ~1.25x beyond);
        noise_std (6,) N/Nm 1 sigma; offset (6,) N/Nm zero offset;
        drift_per_kelvin (6,) N/K, Nm/K; calibration_matrix (6, 6) counts per
        gauge count (default: a Mini45-like matrix for ``rated_range``, N and Nm
        counts); force/torque_unit_code: the units the counts are in."""
        codec.check_base_id(base_id)
        self.bus = bus
        self.measured = MeasuredWrench(wrench_source, noise_std=noise_std, offset=offset,
                                       drift_per_kelvin=drift_per_kelvin, seed=seed, clock=clock)
        self.base_id = base_id
        self.serial = serial
        self.firmware = firmware
        self.counts_per_force, self.counts_per_torque = counts_per_force, counts_per_torque
        self.force_unit_code, self.torque_unit_code = force_unit_code, torque_unit_code
        if calibration_matrix is None:
            calibration_matrix = calibration_from_response(
                mini45_gauge_response(np.asarray(rated_range, dtype=float)), counts_per_force, counts_per_torque
            )
        self.calibration_matrix = np.asarray(calibration_matrix, dtype=np.float32).astype(float)
        if force_unit_code not in codec.FORCE_UNITS or torque_unit_code not in codec.TORQUE_UNITS:
            raise ValueError(f"unknown unit codes force={force_unit_code} torque={torque_unit_code} (HARDWARE.md 2a)")
        force_factor = codec.FORCE_UNITS[force_unit_code][1]
        torque_factor = codec.TORQUE_UNITS[torque_unit_code][1]
        # counts per N / per Nm: counts per device unit over the unit in SI
        self._counts_per_si = np.array([counts_per_force / force_factor] * 3 + [counts_per_torque / torque_factor] * 3)
        # gauges = G @ counts, G the inverse of the (float32) calibration matrix
        self._gauges_per_count = np.linalg.inv(self.calibration_matrix)
        self.faults = 0
        self.active_calibration = 0
        self.baud_code = 0
        self.diagnostic_adc = [2048, 1365, 3300, 2500, 0, 0, 0, 0]
        self.requests_handled = 0
        self.ignored_frames = 0
        self._pending_base_id = base_id
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    # ---- the board's state ----
    def status(self) -> int:
        word = self.faults & 0xFFFF
        low, high = TEMPERATURE_LIMITS_C
        temperature = self.measured.current_temperature_c()
        if temperature > high:
            word |= codec.NetCanOemStatus.TEMPERATURE_TOO_HIGH
        elif temperature < low:
            word |= codec.NetCanOemStatus.TEMPERATURE_TOO_LOW
        if self.active_calibration != 0:
            word |= codec.NetCanOemStatus.BAD_ACTIVE_CALIBRATION
        if word & codec.STATUS_ERRORS:
            word |= codec.NetCanOemStatus.ANY_ERROR
        return int(word)

    def gauges(self) -> tuple[int, ...]:
        """One reading of sg0..sg5 (int16 counts) of the current wrench."""
        raw = np.rint(self._gauges_per_count @ (self.measured.sample() * self._counts_per_si))
        return tuple(int(v) for v in np.clip(raw, INT16_MIN, INT16_MAX))

    # ---- protocol ----
    def handle(self, msg: can.Message) -> list[can.Message]:
        """Reply frames for one received frame (empty when it is not a request for us)."""
        if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame:
            return []
        base, opcode = msg.arbitration_id >> 4, msg.arbitration_id & 0xF
        if base != self.base_id or msg.arbitration_id > 0x7FF:
            return []
        data = bytes(msg.data)
        expected = codec.REQUEST_LENGTH.get(opcode)
        if expected is None or len(data) != expected:
            self.ignored_frames += 1  # e.g. another board's reply layout, or garbage
            return []
        self.requests_handled += 1
        return [self._frame(offset, payload) for offset, payload in self._answer(opcode, data)]

    def _answer(self, opcode: int, data: bytes) -> list[tuple[int, bytes]]:
        if opcode == codec.OP_READ_GAUGES:
            first, second = codec.encode_gauges(self.status(), self.gauges())
            return [(0, first), (1, second)]
        if opcode == codec.OP_CALIBRATION_ROW:
            row = data[0]
            if row > 5:
                self.ignored_frames += 1
                return []
            parts = codec.encode_calibration_row(self.calibration_matrix[row].tolist())
            return list(zip((2, 3, 4), parts))
        if opcode == codec.OP_SERIAL:
            return [(opcode, codec.encode_serial(self.serial))]
        if opcode == codec.OP_SET_CALIBRATION:
            if data[0] > 15:
                self.ignored_frames += 1
                return []
            self.active_calibration = data[0]
            return [(opcode, data)]
        if opcode == codec.OP_COUNTS_PER_UNIT:
            return [(opcode, codec.encode_counts_per_unit(self.counts_per_force, self.counts_per_torque))]
        if opcode == codec.OP_UNIT_CODES:
            return [(opcode, codec.encode_unit_codes(self.force_unit_code, self.torque_unit_code))]
        if opcode == codec.OP_DIAGNOSTIC_ADC:
            channel = data[0]
            value = self.diagnostic_adc[channel] if channel < len(self.diagnostic_adc) else 0
            return [(opcode, codec.encode_diagnostic_adc(value))]
        if opcode == codec.OP_RESET:
            self.base_id = self._pending_base_id
            self.faults &= ~int(codec.NetCanOemStatus.WATCHDOG_RESET)
            return []
        if opcode == codec.OP_SET_BASE_ID:
            if data[0] > codec.MAX_BASE_ID:
                self.ignored_frames += 1
                return []
            self._pending_base_id = data[0]
            return [(opcode, data)]
        if opcode == codec.OP_SET_BAUD:
            self.baud_code = data[0]
            return [(opcode, data)]
        major, minor, build = self.firmware  # OP_FIRMWARE
        return [(opcode, codec.encode_firmware(major, minor, build))]

    def _frame(self, offset: int, payload: bytes) -> can.Message:
        return can.Message(arbitration_id=(self.base_id << 4) | offset, data=payload, is_extended_id=False)

    # ---- reply thread on a python-can bus ----
    def start(self) -> "EmulatedNetCanOem":
        if self.bus is None:
            raise ValueError("EmulatedNetCanOem.start() needs a bus; use handle() without one")
        self._stop.clear()
        self._thread = threading.Thread(target=self._serve, name="emulated-netcanoem", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.bus.recv(timeout=0.1)
                if msg is not None:
                    for reply in self.handle(msg):
                        self.bus.send(reply)
            except can.CanError:
                self.ignored_frames += 1


def constant_wrench(wrench: Sequence[float]) -> WrenchSource:
    value = np.asarray(wrench, dtype=float)
    if value.shape != (6,):
        raise ValueError(f"a wrench has 6 components [fx fy fz tx ty tz], got {value.shape}")
    return lambda: value


def _parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m sim.ati_device",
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
    from sim.rdt_server import EmulatedNetFtRdt
    from sim.socketcand_server import SocketcandServer, SocketcandServerError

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
