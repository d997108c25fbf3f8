"""ATI Net F/T box CAN protocol, short request and bias (HARDWARE.md 2b).

Confirmed: little-endian two's complement; request "short" = 1 data byte 0x02
on the base id, answered on base+5 (Fx, Tx, Fy, Ty as int16) and base+6
(Fz, Tz, status, sample number); bias = 1 data byte 0x04 on the base id.

UNCONFIRMED, therefore carried as configuration values (NetFtCanLayout) rather
than constants: the width of status and sample number in frame base+6 (taken
as u16 each), the reply id offsets, the command bytes, and the 16-bit scaling
(counts per N / per Nm of the short values). The long request (32-bit values
in four frames) is not implemented because its layout is not confirmed.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from drivers.ati.errors import FtProtocolError

MAX_BASE_ID = 0x7FF


@dataclass(frozen=True)
class NetFtCanLayout:
    """Wire settings of the Net F/T CAN protocol that are not confirmed."""

    request_short_byte: int = 0x02
    bias_byte: int = 0x04
    force_frame_offset: int = 5  # Fx, Tx, Fy, Ty
    torque_frame_offset: int = 6  # Fz, Tz, status, sample number
    # int16 counts per newton / per newton-metre of the short values (unconfirmed).
    counts_per_force: float = 100.0
    counts_per_torque: float = 1000.0


_FOUR_I16 = struct.Struct("<hhhh")
_SECOND = struct.Struct("<hhHH")
FRAME_LENGTH = 8


def check_base_id(base_id: int) -> None:
    if not isinstance(base_id, int) or not 0 <= base_id <= MAX_BASE_ID - 6:
        raise FtProtocolError(f"Net F/T CAN base id {base_id!r} is outside 0x000-0x7F9")


def request_short(layout: NetFtCanLayout = NetFtCanLayout()) -> bytes:
    """Payload of the short request (sent on the base id)."""
    return bytes((layout.request_short_byte,))


def request_bias(layout: NetFtCanLayout = NetFtCanLayout()) -> bytes:
    """Payload of the bias command (sent on the base id)."""
    return bytes((layout.bias_byte,))


def encode_short_reply(counts: tuple[int, ...] | list[int], status: int, sample: int) -> tuple[bytes, bytes]:
    """(frame base+5, frame base+6) for int16 counts [Fx, Fy, Fz, Tx, Ty, Tz]."""
    if len(counts) != 6:
        raise FtProtocolError(f"expected 6 values, got {len(counts)}")
    fx, fy, fz, tx, ty, tz = counts
    try:
        return _FOUR_I16.pack(fx, tx, fy, ty), _SECOND.pack(fz, tz, status, sample)
    except struct.error as exc:
        raise FtProtocolError(f"value out of 16-bit range: {exc}") from None


def decode_force_frame(data: bytes | bytearray) -> tuple[int, int, int, int]:
    """(Fx, Tx, Fy, Ty) int16 counts of frame base+5."""
    _check_length(data, "frame base+5")
    return _FOUR_I16.unpack(data)


def decode_torque_frame(data: bytes | bytearray) -> tuple[int, int, int, int]:
    """(Fz, Tz, status, sample number) of frame base+6."""
    _check_length(data, "frame base+6")
    return _SECOND.unpack(data)


def merge_short(first: tuple[int, int, int, int], second: tuple[int, int, int, int]) -> tuple[int, ...]:
    """[Fx, Fy, Fz, Tx, Ty, Tz] counts from the two decoded frames."""
    fx, tx, fy, ty = first
    fz, tz = second[0], second[1]
    return (fx, fy, fz, tx, ty, tz)


def _check_length(data: bytes | bytearray, what: str) -> None:
    if len(data) != FRAME_LENGTH:
        raise FtProtocolError(f"{what}: expected {FRAME_LENGTH} bytes, got {len(data)}")
