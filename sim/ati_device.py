"""Emulated ATI NETCANOEM board (a Mini45: SI-145-5 range by default, sim/emulator/config.py sets SI-580-20) on a CAN bus.

The device turns what the transducer measures (sim/ft_transducer.py: the true
wrench plus offset, thermal drift and noise, N and Nm in the sensor frame)
into raw strain-gauge counts:

    gauges = clip(round(G @ (measured * counts_per_unit)), int16)

with G = inverse of (calibration matrix / counts per unit), so the host's
``M @ gauges / counts_per_unit`` recovers the measured wrench. G is scaled so
that a single axis at the rated range drives its largest gauge to 80 % of
full scale: gauges saturate a little beyond the rated range (~1.25x).

``python -m sim.ati_device_cli`` serves one over socketcand on 127.0.0.1.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Callable, Sequence

import can
import numpy as np

from drivers.ati import netcanoem_codec as codec
from drivers.ati.mini45 import MINI45_SI_145_5_RANGE
from sim.ft_transducer import DEFAULT_DRIFT_PER_KELVIN, DEFAULT_OFFSET, MINI45_NOISE_STD, MeasuredWrench, WrenchSource

GAUGE_FULL_SCALE_FRACTION = 0.8
INT16_MIN, INT16_MAX = -32768, 32767
TEMPERATURE_LIMITS_C = (5.0, 60.0)  # outside: temperature status bits


def mini45_gauge_response(rated_range: np.ndarray = MINI45_SI_145_5_RANGE, seed: int = 145) -> np.ndarray:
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
        rated_range: Sequence[float] = MINI45_SI_145_5_RANGE,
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
        np.maximum(raw, INT16_MIN, out=raw)
        np.minimum(raw, INT16_MAX, out=raw)
        return tuple(raw.astype(np.int64).tolist())  # whole numbers: the casts are exact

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
