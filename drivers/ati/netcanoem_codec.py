"""ATI NETCANOEM board CAN protocol: ids, opcodes and payloads (HARDWARE.md 2a).

Pure functions, no I/O. Standard 11-bit ids ``(base_id << 4) | opcode``, every
multi-byte field big-endian. Gauges are raw int16 strain-gauge counts; the
board has no bias opcode (tare is done on the host).

Response frame ids per opcode:
- 0x0 read gauges: id+0 (8 B: status u16, sg0, sg2, sg4 i16) and id+1
  (6 B: sg1, sg3, sg5 i16), note the interleaved order;
- 0x2 calibration row: id+2, id+3, id+4, each two float32 (columns SG0/1,
  SG2/3, SG4/5);
- every other opcode answers on its own id (id+opcode).
"""

from __future__ import annotations

import enum
import struct
from typing import Sequence

from drivers.ati.errors import FtProtocolError

OP_READ_GAUGES = 0x0
OP_CALIBRATION_ROW = 0x2
OP_SERIAL = 0x5
OP_SET_CALIBRATION = 0x6
OP_COUNTS_PER_UNIT = 0x7
OP_UNIT_CODES = 0x8
OP_DIAGNOSTIC_ADC = 0x9
OP_RESET = 0xC
OP_SET_BASE_ID = 0xD
OP_SET_BAUD = 0xE
OP_FIRMWARE = 0xF

MAX_BASE_ID = 0x7F

# Request payload length per opcode (what a device accepts).
REQUEST_LENGTH = {
    OP_READ_GAUGES: 0,
    OP_CALIBRATION_ROW: 1,
    OP_SERIAL: 0,
    OP_SET_CALIBRATION: 1,
    OP_COUNTS_PER_UNIT: 0,
    OP_UNIT_CODES: 0,
    OP_DIAGNOSTIC_ADC: 1,
    OP_RESET: 0,
    OP_SET_BASE_ID: 1,
    OP_SET_BAUD: 1,
    OP_FIRMWARE: 0,
}

GAUGES_FIRST_LENGTH = 8
GAUGES_SECOND_LENGTH = 6
CALIBRATION_PART_LENGTH = 8
SERIAL_LENGTH = 8
COUNTS_PER_UNIT_LENGTH = 8
UNIT_CODES_LENGTH = 2
DIAGNOSTIC_ADC_LENGTH = 2
FIRMWARE_LENGTH = 4

_GAUGES_FIRST = struct.Struct(">Hhhh")
_GAUGES_SECOND = struct.Struct(">hhh")
_TWO_FLOATS = struct.Struct(">ff")
_COUNTS = struct.Struct(">II")
_U16 = struct.Struct(">H")
_FIRMWARE = struct.Struct(">BBH")

# Unit codes -> (name, factor to SI: newton or newton-metre).
FORCE_UNITS: dict[int, tuple[str, float]] = {
    1: ("lbf", 4.4482216152605),
    2: ("N", 1.0),
    3: ("klbf", 4448.2216152605),
    4: ("kN", 1000.0),
    5: ("kgf", 9.80665),
    6: ("gf", 0.00980665),
}
TORQUE_UNITS: dict[int, tuple[str, float]] = {
    1: ("lbf·in", 0.1129848290276167),
    2: ("lbf·ft", 1.3558179483314004),
    3: ("N·m", 1.0),
    4: ("N·mm", 0.001),
    5: ("kgf·cm", 0.0980665),
    6: ("kN·m", 1000.0),
}


class NetCanOemStatus(enum.IntFlag):
    """Bits of the status word sent with every gauge reading."""

    WATCHDOG_RESET = 1 << 0
    DAC_ADC_TOO_HIGH = 1 << 1
    DAC_ADC_TOO_LOW = 1 << 2
    ANALOG_GROUND_OUT_OF_RANGE = 1 << 3
    SUPPLY_TOO_HIGH = 1 << 4
    SUPPLY_TOO_LOW = 1 << 5
    BAD_ACTIVE_CALIBRATION = 1 << 6
    EEPROM_FAILURE = 1 << 7
    INVALID_CONFIGURATION = 1 << 8
    TEMPERATURE_TOO_HIGH = 1 << 11
    TEMPERATURE_TOO_LOW = 1 << 12
    CAN_BUS_ERROR = 1 << 14
    ANY_ERROR = 1 << 15


# Conditions that keep the readings usable (reported as warnings); every
# other named bit invalidates the measurement (an error).
STATUS_WARNINGS = (
    NetCanOemStatus.WATCHDOG_RESET
    | NetCanOemStatus.TEMPERATURE_TOO_HIGH
    | NetCanOemStatus.TEMPERATURE_TOO_LOW
    | NetCanOemStatus.CAN_BUS_ERROR
)
STATUS_ERRORS = (
    NetCanOemStatus.DAC_ADC_TOO_HIGH
    | NetCanOemStatus.DAC_ADC_TOO_LOW
    | NetCanOemStatus.ANALOG_GROUND_OUT_OF_RANGE
    | NetCanOemStatus.SUPPLY_TOO_HIGH
    | NetCanOemStatus.SUPPLY_TOO_LOW
    | NetCanOemStatus.BAD_ACTIVE_CALIBRATION
    | NetCanOemStatus.EEPROM_FAILURE
    | NetCanOemStatus.INVALID_CONFIGURATION
    | NetCanOemStatus.ANY_ERROR
)


def status_errors(status: int) -> list[str]:
    """Names of the error conditions set in a status word (empty when fine)."""
    return [flag.name for flag in NetCanOemStatus if flag & STATUS_ERRORS and status & flag]


def status_warnings(status: int) -> list[str]:
    """Names of the warning conditions set in a status word."""
    return [flag.name for flag in NetCanOemStatus if flag & STATUS_WARNINGS and status & flag]


def status_is_error(status: int) -> bool:
    """True when the status word marks the reading as invalid."""
    return bool(status & STATUS_ERRORS)


def frame_id(base_id: int, opcode: int) -> int:
    """The 11-bit CAN id of ``opcode`` for a board at ``base_id``."""
    check_base_id(base_id)
    if not 0 <= opcode <= 0xF:
        raise FtProtocolError(f"NETCANOEM opcode {opcode!r} is outside 0x0-0xF")
    return (base_id << 4) | opcode


def split_id(can_id: int) -> tuple[int, int]:
    """(base_id, opcode) of an 11-bit id."""
    if not 0 <= can_id <= 0x7FF:
        raise FtProtocolError(f"CAN id 0x{can_id:X} is not a standard 11-bit id")
    return can_id >> 4, can_id & 0xF


def check_base_id(base_id: int) -> None:
    if not isinstance(base_id, int) or not 0 <= base_id <= MAX_BASE_ID:
        raise FtProtocolError(f"NETCANOEM base id {base_id!r} is outside 0x00-0x7F")


def _one_byte(value: int, what: str, high: int) -> bytes:
    if not isinstance(value, int) or not 0 <= value <= high:
        raise FtProtocolError(f"{what} {value!r} is outside 0-{high}")
    return bytes((value,))


# ---- requests (host -> board): payload bytes ----

def request_calibration_row(row: int) -> bytes:
    """Payload asking for calibration-matrix row 0-5 (Fx, Fy, Fz, Tx, Ty, Tz)."""
    return _one_byte(row, "calibration row", 5)


def request_set_calibration(index: int) -> bytes:
    """Payload selecting the active calibration 0-15."""
    return _one_byte(index, "calibration index", 15)


def request_diagnostic_adc(channel: int) -> bytes:
    return _one_byte(channel, "diagnostic ADC channel", 255)


def request_set_base_id(new_base_id: int) -> bytes:
    check_base_id(new_base_id)
    return bytes((new_base_id,))


def request_set_baud(code: int) -> bytes:
    """Payload of the set-baud opcode (board code, applied after power-cycle)."""
    return _one_byte(code, "baud code", 255)


# ---- responses (board -> host) ----

def encode_gauges(status: int, gauges: Sequence[int]) -> tuple[bytes, bytes]:
    """(frame id+0, frame id+1) payloads for gauges sg0..sg5 in natural order."""
    if len(gauges) != 6:
        raise FtProtocolError(f"expected 6 gauges, got {len(gauges)}")
    try:
        first = _GAUGES_FIRST.pack(status, gauges[0], gauges[2], gauges[4])
        second = _GAUGES_SECOND.pack(gauges[1], gauges[3], gauges[5])
    except struct.error as exc:
        raise FtProtocolError(f"gauge value or status out of range: {exc}") from None
    return first, second


def decode_gauges_first(data: bytes | bytearray) -> tuple[int, int, int, int]:
    """(status, sg0, sg2, sg4) from the 8-byte frame id+0."""
    _check_length(data, GAUGES_FIRST_LENGTH, "gauge frame id+0")
    return _GAUGES_FIRST.unpack(data)


def decode_gauges_second(data: bytes | bytearray) -> tuple[int, int, int]:
    """(sg1, sg3, sg5) from the 6-byte frame id+1."""
    _check_length(data, GAUGES_SECOND_LENGTH, "gauge frame id+1")
    return _GAUGES_SECOND.unpack(data)


def merge_gauges(first: Sequence[int], second: Sequence[int]) -> tuple[int, ...]:
    """sg0..sg5 in natural order from (sg0, sg2, sg4) and (sg1, sg3, sg5)."""
    return (first[0], second[0], first[1], second[1], first[2], second[2])


def encode_calibration_row(values: Sequence[float]) -> tuple[bytes, bytes, bytes]:
    """Payloads of frames id+2, id+3, id+4 for one 6-column matrix row."""
    if len(values) != 6:
        raise FtProtocolError(f"expected 6 calibration values, got {len(values)}")
    return tuple(_TWO_FLOATS.pack(values[i], values[i + 1]) for i in (0, 2, 4))


def decode_calibration_part(data: bytes | bytearray) -> tuple[float, float]:
    """Two float32 matrix entries from one of the frames id+2..id+4."""
    _check_length(data, CALIBRATION_PART_LENGTH, "calibration frame")
    return _TWO_FLOATS.unpack(data)


def encode_serial(serial: str) -> bytes:
    raw = serial.encode("ascii")
    if len(raw) > SERIAL_LENGTH:
        raise FtProtocolError(f"serial {serial!r} is longer than 8 ASCII characters")
    return raw.ljust(SERIAL_LENGTH, b"\x00")


def decode_serial(data: bytes | bytearray) -> str:
    _check_length(data, SERIAL_LENGTH, "serial frame")
    return bytes(data).rstrip(b"\x00 ").decode("ascii", errors="replace")


def encode_counts_per_unit(counts_per_force: int, counts_per_torque: int) -> bytes:
    try:
        return _COUNTS.pack(counts_per_force, counts_per_torque)
    except struct.error as exc:
        raise FtProtocolError(f"counts per unit out of u32 range: {exc}") from None


def decode_counts_per_unit(data: bytes | bytearray) -> tuple[int, int]:
    """(counts per force unit, counts per torque unit)."""
    _check_length(data, COUNTS_PER_UNIT_LENGTH, "counts-per-unit frame")
    return _COUNTS.unpack(data)


def encode_unit_codes(force_code: int, torque_code: int) -> bytes:
    return _one_byte(force_code, "force unit code", 255) + _one_byte(torque_code, "torque unit code", 255)


def decode_unit_codes(data: bytes | bytearray) -> tuple[int, int]:
    """(force unit code, torque unit code); see FORCE_UNITS / TORQUE_UNITS."""
    _check_length(data, UNIT_CODES_LENGTH, "unit-code frame")
    return data[0], data[1]


def encode_diagnostic_adc(value: int) -> bytes:
    try:
        return _U16.pack(value)
    except struct.error as exc:
        raise FtProtocolError(f"ADC value out of u16 range: {exc}") from None


def decode_diagnostic_adc(data: bytes | bytearray) -> int:
    _check_length(data, DIAGNOSTIC_ADC_LENGTH, "diagnostic ADC frame")
    return _U16.unpack(data)[0]


def encode_firmware(major: int, minor: int, build: int) -> bytes:
    try:
        return _FIRMWARE.pack(major, minor, build)
    except struct.error as exc:
        raise FtProtocolError(f"firmware version out of range: {exc}") from None


def decode_firmware(data: bytes | bytearray) -> tuple[int, int, int]:
    """(major, minor, build)."""
    _check_length(data, FIRMWARE_LENGTH, "firmware frame")
    return _FIRMWARE.unpack(data)


def _check_length(data: bytes | bytearray, expected: int, what: str) -> None:
    if len(data) != expected:
        raise FtProtocolError(f"{what}: expected {expected} bytes, got {len(data)}")
