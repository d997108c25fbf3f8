"""ROS 2 message definitions and fixed-layout CDR codecs for the recorder's types.

Every message the recorder writes at 1 kHz has a fixed size (constant frame
ids, joint names and array lengths), so a batch of N messages is one numpy
structured array over a repeated byte template: the numeric fields are
filled column-wise and the bytes sliced into N messages. The layout follows
XCDR1 little endian as ROS 2 (Fast DDS / CycloneDDS) writes it: a 4-byte
encapsulation header ``00 01 00 00``, then fields with natural alignment
counted from the end of that header; strings are a uint32 length including
the terminating NUL, then the bytes; sequences a uint32 count, then elements.

The schema text is the concatenated ``ros2msg`` form (dependencies after a
line of ``=`` and ``MSG: pkg/Type``) that rosbag2 and mcap_ros2 write, so
Foxglove, ``ros2 bag`` and ``mcap_ros2.decoder.DecoderFactory`` read it.
"""
from __future__ import annotations

from dataclasses import dataclass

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


def split_stamp(log_time_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nanoseconds since the epoch to ROS (sec, nanosec)."""
    t = np.asarray(log_time_ns, dtype=np.int64)
    return t // 1_000_000_000, t % 1_000_000_000
