"""ATI Net F/T Raw Data Transfer (RDT) over UDP (HARDWARE.md 2c).

Request: 8 bytes big-endian, u16 header 0x1234, u16 command, u32 sample count
(0 = stream until stopped). Reply records: 36 bytes big-endian, u32
rdt_sequence, u32 ft_sequence, u32 status, i32 Fx Fy Fz Tx Ty Tz in counts
(divide by counts per force / torque from the box's configuration). Buffered
mode packs several records back to back in one datagram.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from drivers.ati.errors import FtProtocolError

RDT_PORT = 49152
HEADER = 0x1234

CMD_STOP = 0x0000
CMD_START_REALTIME = 0x0002
CMD_START_BUFFERED = 0x0003
CMD_START_MULTI_UNIT = 0x0004
CMD_RESET_THRESHOLD_LATCH = 0x0041
CMD_SET_SOFTWARE_BIAS = 0x0042

COMMANDS = frozenset(
    {CMD_STOP, CMD_START_REALTIME, CMD_START_BUFFERED, CMD_START_MULTI_UNIT,
     CMD_RESET_THRESHOLD_LATCH, CMD_SET_SOFTWARE_BIAS}
)

REQUEST_LENGTH = 8
RECORD_LENGTH = 36

_REQUEST = struct.Struct(">HHI")
_RECORD = struct.Struct(">III6i")


@dataclass(frozen=True, slots=True)
class RdtRecord:
    rdt_sequence: int
    ft_sequence: int
    status: int
    counts: tuple[int, int, int, int, int, int]  # Fx Fy Fz Tx Ty Tz, counts


def encode_request(command: int, sample_count: int = 0) -> bytes:
    if command not in COMMANDS:
        raise FtProtocolError(f"unknown RDT command 0x{command:04X}")
    if not 0 <= sample_count <= 0xFFFFFFFF:
        raise FtProtocolError(f"RDT sample count {sample_count} is outside u32")
    return _REQUEST.pack(HEADER, command, sample_count)


def decode_request(data: bytes | bytearray) -> tuple[int, int]:
    """(command, sample count) of an 8-byte request."""
    if len(data) != REQUEST_LENGTH:
        raise FtProtocolError(f"RDT request: expected 8 bytes, got {len(data)}")
    header, command, count = _REQUEST.unpack(data)
    if header != HEADER:
        raise FtProtocolError(f"RDT request header 0x{header:04X} is not 0x1234")
    if command not in COMMANDS:
        raise FtProtocolError(f"unknown RDT command 0x{command:04X}")
    return command, count


def encode_record(record: RdtRecord) -> bytes:
    try:
        return _RECORD.pack(record.rdt_sequence, record.ft_sequence, record.status, *record.counts)
    except struct.error as exc:
        raise FtProtocolError(f"RDT record field out of range: {exc}") from None


def decode_datagram(data: bytes | bytearray) -> list[RdtRecord]:
    """Every record of a realtime (one record) or buffered (several) datagram.

    A datagram whose length is not a positive multiple of 36 is rejected as a
    whole: a truncated tail means the framing cannot be trusted.
    """
    n, rest = divmod(len(data), RECORD_LENGTH)
    if n == 0 or rest:
        raise FtProtocolError(f"RDT datagram of {len(data)} bytes is not a multiple of 36")
    return [
        RdtRecord(v[0], v[1], v[2], v[3:9])
        for v in _RECORD.iter_unpack(data)
    ]


def decode_newest(data: bytes | bytearray) -> tuple[RdtRecord, int]:
    """(last record, number of records) of a datagram, decoding only the last."""
    n, rest = divmod(len(data), RECORD_LENGTH)
    if n == 0 or rest:
        raise FtProtocolError(f"RDT datagram of {len(data)} bytes is not a multiple of 36")
    v = _RECORD.unpack_from(data, (n - 1) * RECORD_LENGTH)
    return RdtRecord(v[0], v[1], v[2], v[3:9]), n
