"""KUKA FRI 1.0 (KRC2 lr) datagram codec.

Layouts follow shared/HARDWARE.md section 1: little-endian, float32 and
u16/i32/u32 only, 4-byte aligned. The measurement (KRC -> remote) is 916
bytes, the command (remote -> KRC) 376 bytes. Both are numpy structured
dtypes with explicit offsets, so decoding is a zero-copy view of the datagram
and encoding writes into one preallocated record: nothing is allocated per
cycle but the bytes handed to the socket.

Frames (``*_cart_pos``, ``cart_pos``) are 3x4 [R|p] row-major, metres.
Task-frame wrenches (``est_ext_tcp_ft``, ``add_tcp_ft``) are ordered
[Fx, Fy, Fz, Tz, Ty, Tx] (N, Nm). Cartesian stiffness is N/m and Nm/rad
ordered [x, y, z, A(Rz), B(Ry), C(Rx)]; damping is normalised (0.7 typical).
"""
from __future__ import annotations

import enum
import struct

import numpy as np

MSR_SIZE = 916
CMD_SIZE = 376
MSR_DATAGRAM_ID = 0x2006
CMD_DATAGRAM_ID = 0x1005
SEQ_MODULUS = 1 << 16
NUM_JOINTS = 7


class FriState(enum.IntEnum):
    OFF = 0
    MON = 1
    CMD = 2


class FriQuality(enum.IntEnum):
    UNACCEPTABLE = 0
    BAD = 1
    OK = 2
    PERFECT = 3


class ControlMode(enum.IntEnum):
    """robot.control in the measurement."""

    OTHER = 0
    POSITION = 1
    CART_IMP = 2
    JNT_IMP = 3


class KrlStrategy(enum.IntEnum):
    """KRL ``$stiffness.strategy`` values matching each ControlMode."""

    POSITION = 10
    CART_IMP = 20
    JNT_IMP = 30


STRATEGY_TO_CONTROL = {
    KrlStrategy.POSITION: ControlMode.POSITION,
    KrlStrategy.CART_IMP: ControlMode.CART_IMP,
    KrlStrategy.JNT_IMP: ControlMode.JNT_IMP,
}


class CmdFlags(enum.IntFlag):
    JNTPOS = 0x0001
    JNTVEL = 0x0002  # exists in the header, not supported by the KRC
    JNTTRQ = 0x0004
    JNTSTIFF = 0x0010
    JNTDAMP = 0x0020
    CARTPOS = 0x0100
    CARTVEL = 0x0200  # exists in the header, not supported by the KRC
    TCPFT = 0x0400
    CARTSTIFF = 0x1000
    CARTDAMP = 0x2000


#: The only flag sets that fit each controller (HARDWARE.md, duty 4).
FLAGS_FOR_CONTROL = {
    ControlMode.POSITION: CmdFlags.JNTPOS,
    ControlMode.JNT_IMP: CmdFlags.JNTPOS | CmdFlags.JNTTRQ | CmdFlags.JNTSTIFF | CmdFlags.JNTDAMP,
    ControlMode.CART_IMP: CmdFlags.CARTPOS | CmdFlags.TCPFT | CmdFlags.CARTSTIFF | CmdFlags.CARTDAMP,
}

_HEADER = [
    ("send_seq", "<u2"),
    ("refl_seq", "<u2"),
    ("packet_size", "<u2"),
    ("datagram_id", "<u2"),
]
_KRL = [
    ("krl_real", "<f4", (16,)),
    ("krl_int", "<i4", (16,)),
    ("krl_bool", "<u2"),
    ("krl_fill", "<u2"),
]

MSR_DTYPE = np.dtype(
    _HEADER
    + _KRL
    + [
        # interface state
        ("timestamp", "<f4"),
        ("state", "<u2"),
        ("quality", "<u2"),
        ("desired_msr_sample_time", "<f4"),
        ("desired_cmd_sample_time", "<f4"),
        ("safety_limits", "<f4"),
        # interface statistics
        ("answer_rate", "<f4"),
        ("latency", "<f4"),
        ("jitter", "<f4"),
        ("miss_rate", "<f4"),
        ("miss_counter", "<u4"),
        # robot state
        ("power", "<u2"),
        ("control", "<u2"),
        ("error", "<u2"),
        ("warning", "<u2"),
        ("temperature", "<f4", (7,)),
        # robot data
        ("msr_jnt_pos", "<f4", (7,)),
        ("msr_cart_pos", "<f4", (12,)),
        ("cmd_jnt_pos", "<f4", (7,)),
        ("cmd_jnt_pos_fri_offset", "<f4", (7,)),
        ("cmd_cart_pos", "<f4", (12,)),
        ("cmd_cart_pos_fri_offset", "<f4", (12,)),
        ("msr_jnt_trq", "<f4", (7,)),
        ("est_ext_jnt_trq", "<f4", (7,)),
        ("est_ext_tcp_ft", "<f4", (6,)),
        ("jacobian", "<f4", (42,)),
        ("mass_matrix", "<f4", (49,)),
        ("gravity", "<f4", (7,)),
    ]
)

CMD_DTYPE = np.dtype(
    _HEADER
    + _KRL
    + [
        ("cmd_flags", "<u4"),
        ("jnt_pos", "<f4", (7,)),
        ("cart_pos", "<f4", (12,)),
        ("add_jnt_trq", "<f4", (7,)),
        ("add_tcp_ft", "<f4", (6,)),
        ("jnt_stiffness", "<f4", (7,)),
        ("jnt_damping", "<f4", (7,)),
        ("cart_stiffness", "<f4", (6,)),
        ("cart_damping", "<f4", (6,)),
    ]
)

assert MSR_DTYPE.itemsize == MSR_SIZE and CMD_DTYPE.itemsize == CMD_SIZE

#: struct formats from HARDWARE.md, kept for cross-checking the dtypes.
MSR_STRUCT_FORMAT = "<4H 16f16iHH fHHfff ffffI 4H7f 7f12f7f7f12f12f7f7f6f42f49f7f"
CMD_STRUCT_FORMAT = "<4H 16f16iHH I7f12f7f6f7f7f6f6f"


def field_struct(dtype: np.dtype, *names: str) -> tuple[struct.Struct, int]:
    """A struct.Struct for the consecutive scalar fields ``names`` of ``dtype``, and its byte offset.

    For the 1 kHz path: ``unpack_from(buf, offset)`` of a few scalars costs less
    than numpy field access, and the offsets come from the one layout above.
    """
    fields = dtype.fields
    offset = fields[names[0]][1]
    codes, at = [], offset
    for name in names:
        sub, field_offset = fields[name][:2]
        if field_offset != at or sub.shape != () or sub.byteorder not in "<|=":
            raise ValueError(f"FRI field {name!r} is not a little-endian scalar at byte {at}")
        codes.append(sub.char)
        at += sub.itemsize
    return struct.Struct("<" + "".join(codes)), offset


def field_slots(dtype: np.dtype, name: str) -> slice:
    """The 4-byte slots (byte offset / 4) field ``name`` of ``dtype`` occupies."""
    sub, offset = dtype.fields[name][:2]
    return slice(offset // 4, (offset + sub.itemsize) // 4)


def float32_slots(dtype: np.dtype) -> np.ndarray:
    """Which 4-byte slots of ``dtype`` (byte offset / 4) hold float32 values (bool, one per slot)."""
    slots = np.zeros(dtype.itemsize // 4, bool)
    for sub, offset in (spec[:2] for spec in dtype.fields.values()):
        if sub.base == np.dtype("<f4"):
            slots[offset // 4 : offset // 4 + int(np.prod(sub.shape, dtype=int))] = True
    return slots


class FriDecodeError(ValueError):
    """A datagram that is not a valid FRI 1.0 measurement or command."""


def next_seq(seq: int) -> int:
    """The u16 sequence counter after ``seq`` (wraps 65535 -> 0)."""
    return (seq + 1) % SEQ_MODULUS


def seq_reached(newest: int, seq: int) -> bool:
    """Whether the u16 counter ``newest`` is ``seq`` or later, across the wrap (``seq`` counts as
    earlier when it lies less than half the modulus behind)."""
    return (int(newest) - int(seq)) % SEQ_MODULUS < SEQ_MODULUS // 2


def new_measurement() -> np.ndarray:
    """A zeroed 0-d measurement record with a valid header."""
    rec = np.zeros((), MSR_DTYPE)
    rec["packet_size"] = MSR_SIZE
    rec["datagram_id"] = MSR_DATAGRAM_ID
    return rec


def new_command() -> np.ndarray:
    """A zeroed 0-d command record with a valid header."""
    rec = np.zeros((), CMD_DTYPE)
    rec["packet_size"] = CMD_SIZE
    rec["datagram_id"] = CMD_DATAGRAM_ID
    return rec


def _decode(buf, dtype: np.dtype, size: int, datagram_id: int, what: str) -> np.ndarray:
    if len(buf) != size:
        raise FriDecodeError(f"{what} datagram is {len(buf)} bytes, expected {size}")
    rec = np.frombuffer(buf, dtype=dtype, count=1)[0]
    if rec["datagram_id"] != datagram_id:
        raise FriDecodeError(
            f"{what} datagram id is 0x{int(rec['datagram_id']):04X}, expected 0x{datagram_id:04X}"
        )
    if rec["packet_size"] != size:
        raise FriDecodeError(f"{what} header packetSize is {int(rec['packet_size'])}, expected {size}")
    return rec


def decode_measurement(buf) -> np.void:
    """A read-only view of a 916-byte measurement; raises FriDecodeError."""
    return _decode(buf, MSR_DTYPE, MSR_SIZE, MSR_DATAGRAM_ID, "measurement")


def decode_command(buf) -> np.void:
    """A read-only view of a 376-byte command; raises FriDecodeError."""
    return _decode(buf, CMD_DTYPE, CMD_SIZE, CMD_DATAGRAM_ID, "command")


def encode(rec: np.ndarray) -> bytes:
    """The wire bytes of a measurement or command record."""
    return rec.tobytes()


# -- conventions of the fields: the one home of each (callers import these) ----------

#: FRI six-vectors [x, y, z, A(Rz), B(Ry), C(Rx)] and task-frame wrenches
#: [Fx, Fy, Fz, Tz, Ty, Tx] <-> [x, y, z, rx, ry, rz] and [fx, fy, fz, tx, ty, tz]:
#: index with it along the last axis, either way (the permutation is its own inverse).
FRI_TO_XYZ = np.array([0, 1, 2, 5, 4, 3])
FRI_TO_XYZ.setflags(write=False)


def wrench_from_tcp_ft(tcp_ft) -> np.ndarray:
    """KRC task-frame wrenches (..., 6) [Fx Fy Fz Tz Ty Tx] to [fx fy fz tx ty tz] (float64)."""
    return np.asarray(tcp_ft, dtype=np.float64)[..., FRI_TO_XYZ]


def wrench_to_tcp_ft(wrench) -> np.ndarray:
    """Wrenches (..., 6) [fx fy fz tx ty tz] to the KRC's addTcpFT order [Fx Fy Fz Tz Ty Tx]."""
    return np.asarray(wrench, dtype=np.float64)[..., FRI_TO_XYZ]


def frame_to_matrix(frame) -> np.ndarray:
    """An FRI frame, 12 floats 3x4 [R|p] row-major (metres), to its 4x4 homogeneous matrix.
    A 3x4 or 4x4 matrix is accepted too (its first three rows are taken)."""
    values = np.asarray(frame, dtype=float)
    if values.shape == (12,):
        values = values.reshape(3, 4)
    elif values.shape not in ((3, 4), (4, 4)):
        raise ValueError(f"an FRI frame has 12 values (3x4 [R|p] row-major) or is a 4x4 matrix, "
                         f"got shape {values.shape}")
    matrix = np.eye(4)
    matrix[:3, :] = values[:3, :]
    return matrix


def matrix_to_frame(matrix) -> np.ndarray:
    """4x4 (or 3x4) homogeneous matrix -> FRI 12-float row-major frame."""
    return np.asarray(matrix, dtype=float)[:3, :4].reshape(12)


def frames_to_rotations_positions(frames) -> tuple[np.ndarray, np.ndarray]:
    """FRI frames (N, 12) to rotations (N, 3, 3) and positions (N, 3) in metres (views when
    the input is float64)."""
    m = np.asarray(frames, dtype=np.float64).reshape(-1, 3, 4)
    return m[:, :, :3], m[:, :, 3]


def mirror_current_command(msr, cmd: np.ndarray) -> None:
    """Write the KRC's current total command into ``cmd`` (duty 3).

    While not in CMD (or with drives off) the remote must echo
    cmdJntPos + cmdJntPosFriOffset (and the Cartesian equivalent, added
    element-wise as the FRI documentation gives it), or the KRC raises an
    interpolation error when it switches to CMD.
    """
    np.add(msr["cmd_jnt_pos"], msr["cmd_jnt_pos_fri_offset"], out=cmd["jnt_pos"])
    np.add(msr["cmd_cart_pos"], msr["cmd_cart_pos_fri_offset"], out=cmd["cart_pos"])
