"""ROS 2 message definitions and CDR codecs for the recorder's types.

Every message the recorder writes at 1 kHz has a fixed size (constant frame
ids, joint names and array lengths), so a batch of N messages is one numpy
structured array over a repeated byte template: the numeric fields are
filled column-wise and the bytes sliced into N messages. Low-rate messages
with strings and sequences (events, link diagnostics) go through
:class:`CdrWriter` / :class:`CdrReader`, one message at a time. The layout follows
XCDR1 little endian as ROS 2 (Fast DDS / CycloneDDS) writes it: a 4-byte
encapsulation header ``00 01 00 00``, then fields with natural alignment
counted from the end of that header; strings are a uint32 length including
the terminating NUL, then the bytes; sequences a uint32 count, then elements.

The schema text is the concatenated ``ros2msg`` form (dependencies after a
line of ``=`` and ``MSG: pkg/Type``) that rosbag2 and mcap_ros2 write, so
Foxglove, ``ros2 bag``, ``rosbags`` and ``mcap_ros2.decoder.DecoderFactory``
read it. Types with no standard equivalent are the appliance's own
``appliance_msgs/msg/...`` definitions, carried in full in each file's
schema records (no ROS installation needed to read them).
"""
from __future__ import annotations

from dataclasses import dataclass

import struct

import numpy as np

_SEPARATOR = "=" * 80

_TIME = "int32 sec\nuint32 nanosec\n"
_HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
_POINT = "float64 x\nfloat64 y\nfloat64 z\n"
_QUATERNION = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
_VECTOR3 = "float64 x\nfloat64 y\nfloat64 z\n"


def _concatenate(main: str, dependencies: list[tuple[str, str]]) -> str:
    parts = [main]
    for name, text in dependencies:
        parts.append(f"{_SEPARATOR}\nMSG: {name}\n{text}")
    return "".join(parts)


JOINT_STATE_MSGDEF = _concatenate(
    "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n",
    [("std_msgs/Header", _HEADER), ("builtin_interfaces/Time", _TIME)],
)
POSE_STAMPED_MSGDEF = _concatenate(
    "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
    [
        ("std_msgs/Header", _HEADER),
        ("builtin_interfaces/Time", _TIME),
        ("geometry_msgs/Pose", "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n"),
        ("geometry_msgs/Point", _POINT),
        ("geometry_msgs/Quaternion", _QUATERNION),
    ],
)
WRENCH_STAMPED_MSGDEF = _concatenate(
    "std_msgs/Header header\ngeometry_msgs/Wrench wrench\n",
    [
        ("std_msgs/Header", _HEADER),
        ("builtin_interfaces/Time", _TIME),
        ("geometry_msgs/Wrench", "geometry_msgs/Vector3 force\ngeometry_msgs/Vector3 torque\n"),
        ("geometry_msgs/Vector3", _VECTOR3),
    ],
)

_KEY_VALUE = "string key\nstring value\n"

DIAGNOSTIC_ARRAY_MSGDEF = _concatenate(
    "std_msgs/Header header\ndiagnostic_msgs/DiagnosticStatus[] status\n",
    [
        ("std_msgs/Header", _HEADER),
        ("builtin_interfaces/Time", _TIME),
        (
            "diagnostic_msgs/DiagnosticStatus",
            "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\n"
            "byte level\nstring name\nstring message\nstring hardware_id\ndiagnostic_msgs/KeyValue[] values\n",
        ),
        ("diagnostic_msgs/KeyValue", _KEY_VALUE),
    ],
)

# The appliance's own types. Units: seconds, N/m, N m/rad; see drivers/types.py for the fields' sources.
LINK_CYCLE_MSGDEF = _concatenate(
    "# One cycle of the real-time link (KUKA FRI 1.0 remote side), as the host saw it.\n"
    "# header.stamp: the host's receive time of the KRC measurement (Unix clock).\n"
    "uint8 MODE_MONITOR=0\nuint8 MODE_HOLD=1\nuint8 MODE_TEACH=2\nuint8 MODE_EXECUTE=3\nuint8 MODE_STOPPED=4\n"
    "std_msgs/Header header\n"
    "uint64 cycle  # link cycle counter\n"
    "float64 t_host_s  # host monotonic time the measurement arrived\n"
    "float64 krc_time_s  # the KRC's own timestamp\n"
    "float64 controller_time_s  # controller clock since the episode's first cycle: unwrapped sendSeqCount x cycle\n"
    "uint16 krc_seq  # FRI sendSeqCount\n"
    "uint8 fri_state  # 0 OFF, 1 MON, 2 CMD\n"
    "uint8 quality  # 0 UNACCEPTABLE, 1 BAD, 2 OK, 3 PERFECT\n"
    "uint8 control  # control mode the KRC reports\n"
    "uint8 mode  # MODE_*\n"
    "uint16 power  # drive power bits\n"
    "float32 answer_latency_s  # measurement arrival to command sent\n"
    "uint32 safety_flags  # 1 step clamped, 2 force clamped, 4 watchdog hold, 8 link lost, 16 force stop, 32 workspace\n"
    "uint32 cmd_flags  # FRI cmdFlags sent\n"
    "uint32 trajectory_id  # 0 when not executing\n"
    "uint32 trajectory_index\n"
    "bool ft_valid  # an F/T sample belongs to this cycle\n"
    "bool ft_saturated\n"
    "uint16 ft_status  # the sensor's status word\n"
    "uint32 ft_counter\n"
    "float64 ft_t_host_s  # host monotonic time of the F/T sample\n"
    "float64[6] setpoint_cart_stiffness  # N/m x3, N m/rad x3\n"
    "float64[6] setpoint_cart_damping  # normalised\n",
    [("std_msgs/Header", _HEADER), ("builtin_interfaces/Time", _TIME)],
)
EVENT_MSGDEF = _concatenate(
    "# Something that happened during an episode: a mode change, an operator entry, an annotation.\n"
    "# header.stamp: when it happened (Unix clock). values: its data, numbers and other JSON values as JSON text.\n"
    "std_msgs/Header header\n"
    "string kind\n"
    "float64 t_host_s  # host monotonic time\n"
    "diagnostic_msgs/KeyValue[] values\n",
    [("std_msgs/Header", _HEADER), ("builtin_interfaces/Time", _TIME), ("diagnostic_msgs/KeyValue", _KEY_VALUE)],
)


class CdrWriter:
    """Serialises one XCDR1 little-endian message field by field (alignment from the end of the header)."""

    def __init__(self) -> None:
        self._buffer = bytearray(b"\x00\x01\x00\x00")

    def _align(self, size: int) -> None:
        self._buffer += bytes((-(len(self._buffer) - 4)) % size)

    def _pack(self, fmt: str, value) -> "CdrWriter":
        size = struct.calcsize(fmt)
        self._align(size)
        self._buffer += struct.pack("<" + fmt, value)
        return self

    def uint8(self, value: int) -> "CdrWriter":
        return self._pack("B", value)

    def uint32(self, value: int) -> "CdrWriter":
        return self._pack("I", value)

    def int32(self, value: int) -> "CdrWriter":
        return self._pack("i", value)

    def float64(self, value: float) -> "CdrWriter":
        return self._pack("d", value)

    def string(self, text: str) -> "CdrWriter":
        data = text.encode() + b"\x00"
        self.uint32(len(data))
        self._buffer += data
        return self

    def header(self, stamp_ns: int, frame_id: str) -> "CdrWriter":
        return self.int32(stamp_ns // 1_000_000_000).uint32(stamp_ns % 1_000_000_000).string(frame_id)

    def key_values(self, pairs: list[tuple[str, str]]) -> "CdrWriter":
        self.uint32(len(pairs))
        for key, value in pairs:
            self.string(key).string(value)
        return self

    def bytes(self) -> bytes:
        return bytes(self._buffer)


class CdrReader:
    """Reads what :class:`CdrWriter` writes, field by field."""

    def __init__(self, data: bytes) -> None:
        if len(data) < 4 or data[1] != 0x01:
            raise ValueError("not a little-endian CDR message")
        self._data = data
        self._offset = 4

    def _unpack(self, fmt: str):
        size = struct.calcsize(fmt)
        self._offset += (-(self._offset - 4)) % size
        (value,) = struct.unpack_from("<" + fmt, self._data, self._offset)
        self._offset += size
        return value

    def uint8(self) -> int:
        return self._unpack("B")

    def uint32(self) -> int:
        return self._unpack("I")

    def int32(self) -> int:
        return self._unpack("i")

    def float64(self) -> float:
        return self._unpack("d")

    def string(self) -> str:
        length = self.uint32()
        if length < 1 or self._offset + length > len(self._data):
            raise ValueError("bad CDR string length")
        text = self._data[self._offset : self._offset + length - 1].decode()
        self._offset += length
        return text

    def header(self) -> tuple[int, str]:
        sec, nanosec = self.int32(), self.uint32()
        return sec * 1_000_000_000 + nanosec, self.string()

    def key_values(self) -> list[tuple[str, str]]:
        return [(self.string(), self.string()) for _ in range(self.uint32())]


class _LayoutBuilder:
    """Accumulates a CDR byte template and the offsets of its numeric fields."""

    def __init__(self) -> None:
        self.template = bytearray(b"\x00\x01\x00\x00")
        self.names: list[str] = []
        self.formats: list = []
        self.offsets: list[int] = []

    def _align(self, size: int) -> None:
        self.template += bytes((-(len(self.template) - 4)) % size)

    def _field(self, name: str, fmt, size: int, alignment: int) -> None:
        self._align(alignment)
        self.names.append(name)
        self.formats.append(fmt)
        self.offsets.append(len(self.template))
        self.template += bytes(size)

    def header(self, frame_id: str) -> None:
        self._field("sec", "<i4", 4, 4)
        self._field("nanosec", "<u4", 4, 4)
        self.constant_string(frame_id)

    def constant_string(self, text: str) -> None:
        data = text.encode() + b"\x00"
        self.constant_uint32(len(data))
        self.template += data

    def constant_uint32(self, value: int) -> None:
        self._align(4)
        self.template += int(value).to_bytes(4, "little")

    def scalar(self, name: str, fmt: str) -> None:
        """One numeric field of numpy type ``fmt`` ('<u8', '<f4', 'u1', ...), naturally aligned."""
        size = np.dtype(fmt).itemsize
        self._field(name, fmt, size, size)

    def float64s(self, name: str, count: int) -> None:
        self._field(name, ("<f8", (count,)), 8 * count, 8)

    def float64_sequence(self, name: str, count: int) -> None:
        self.constant_uint32(count)
        if count:
            self.float64s(name, count)

    def build(self) -> "FixedCdrLayout":
        dtype = np.dtype(
            {"names": self.names, "formats": self.formats, "offsets": self.offsets, "itemsize": len(self.template)}
        )
        return FixedCdrLayout(bytes(self.template), dtype)


_TILES: dict[bytes, np.ndarray] = {}  # repeated templates, reused across batches


@dataclass(frozen=True)
class FixedCdrLayout:
    """A fixed-size CDR message: its byte template and a dtype over its numeric fields."""

    template: bytes
    dtype: np.dtype

    @property
    def size(self) -> int:
        return len(self.template)

    def new_batch(self, count: int) -> tuple[np.ndarray, np.ndarray]:
        """(raw uint8 (count, size), structured view (count,)) filled with the template."""
        tiled = _TILES.get(self.template)
        if tiled is None or len(tiled) < count:
            tiled = np.tile(np.frombuffer(self.template, dtype=np.uint8), (max(count, 64), 1))
            _TILES[self.template] = tiled
        raw = tiled[:count].copy()
        return raw, raw.reshape(-1).view(self.dtype)

    def decode_batch(self, blob: bytes | np.ndarray) -> np.ndarray:
        """Structured array over ``count * size`` concatenated message bytes."""
        raw = np.frombuffer(blob, dtype=np.uint8)
        if raw.size % self.size:
            raise ValueError(f"{raw.size} bytes are not a whole number of {self.size}-byte messages")
        return raw.view(self.dtype)


def pose_stamped_layout(frame_id: str) -> FixedCdrLayout:
    """geometry_msgs/msg/PoseStamped: fields sec, nanosec, position (3), orientation (x, y, z, w)."""
    b = _LayoutBuilder()
    b.header(frame_id)
    b.float64s("position", 3)
    b.float64s("orientation", 4)
    return b.build()


def wrench_stamped_layout(frame_id: str) -> FixedCdrLayout:
    """geometry_msgs/msg/WrenchStamped: fields sec, nanosec, force (3), torque (3)."""
    b = _LayoutBuilder()
    b.header(frame_id)
    b.float64s("force", 3)
    b.float64s("torque", 3)
    return b.build()


def joint_state_layout(
    frame_id: str, joint_names: tuple[str, ...], position: bool, velocity: bool, effort: bool
) -> FixedCdrLayout:
    """sensor_msgs/msg/JointState with the chosen arrays present (others empty)."""
    b = _LayoutBuilder()
    b.header(frame_id)
    b.constant_uint32(len(joint_names))
    for name in joint_names:
        b.constant_string(name)
    n = len(joint_names)
    b.float64_sequence("position", n if position else 0)
    b.float64_sequence("velocity", n if velocity else 0)
    b.float64_sequence("effort", n if effort else 0)
    return b.build()


# LinkCycle's fields after the header, in message order (name, numpy type, fixed array length or 0).
LINK_CYCLE_FIELDS = (
    ("cycle", "<u8", 0),
    ("t_host_s", "<f8", 0),
    ("krc_time_s", "<f8", 0),
    ("controller_time_s", "<f8", 0),
    ("krc_seq", "<u2", 0),
    ("fri_state", "u1", 0),
    ("quality", "u1", 0),
    ("control", "u1", 0),
    ("mode", "u1", 0),
    ("power", "<u2", 0),
    ("answer_latency_s", "<f4", 0),
    ("safety_flags", "<u4", 0),
    ("cmd_flags", "<u4", 0),
    ("trajectory_id", "<u4", 0),
    ("trajectory_index", "<u4", 0),
    ("ft_valid", "u1", 0),
    ("ft_saturated", "u1", 0),
    ("ft_status", "<u2", 0),
    ("ft_counter", "<u4", 0),
    ("ft_t_host_s", "<f8", 0),
    ("setpoint_cart_stiffness", "<f8", 6),
    ("setpoint_cart_damping", "<f8", 6),
)


def link_cycle_layout() -> FixedCdrLayout:
    """appliance_msgs/msg/LinkCycle: sec, nanosec, then :data:`LINK_CYCLE_FIELDS`."""
    b = _LayoutBuilder()
    b.header("")
    for name, fmt, count in LINK_CYCLE_FIELDS:
        if count:
            b.float64s(name, count)
        else:
            b.scalar(name, fmt)
    return b.build()


def split_stamp(log_time_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nanoseconds since the epoch to ROS (sec, nanosec)."""
    t = np.asarray(log_time_ns, dtype=np.int64)
    return t // 1_000_000_000, t % 1_000_000_000
