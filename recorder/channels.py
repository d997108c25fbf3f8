"""The recorder's channel list: topic, ROS 2 type, frame and CDR layout of every stream.

Per-cycle streams are ROS 2 CDR messages with a fixed layout; their MCAP
``sequence`` is the link cycle counter modulo 2**32 (the reader aligns by it),
their ``log_time`` the cycle's host time on the Unix clock. Low-rate streams
with no fitting ROS type are JSON with a JSON schema.
"""
from __future__ import annotations

from dataclasses import dataclass

from recorder.ros2_types import (
    JOINT_STATE_MSGDEF,
    POSE_STAMPED_MSGDEF,
    WRENCH_STAMPED_MSGDEF,
    FixedCdrLayout,
    joint_state_layout,
    pose_stamped_layout,
    wrench_stamped_layout,
)

JOINT_NAMES = ("A1", "A2", "E1", "A3", "A4", "A5", "A6")  # KUKA LWR 4+ axis names, base to flange

FRAME_BASE = "base"  # the KRC's robot base frame
FRAME_TASK = "tcp"  # the KRC's task (TCP) frame of estExtTcpFT / setpoint forces
FRAME_SENSOR = "ft_sensor"  # the F/T sensor's sensing frame

JOINT_STATE = "sensor_msgs/msg/JointState"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"

MSGDEFS = {JOINT_STATE: JOINT_STATE_MSGDEF, POSE_STAMPED: POSE_STAMPED_MSGDEF, WRENCH_STAMPED: WRENCH_STAMPED_MSGDEF}

# rosbag2 reads the QoS a topic was offered with from this channel metadata (reliable, volatile, keep-last).
_MAX_DURATION = "    sec: 9223372036\n    nsec: 854775807\n"
OFFERED_QOS_PROFILES = (
    "- history: 1\n  depth: 1000\n  reliability: 1\n  durability: 2\n"
    f"  deadline:\n{_MAX_DURATION}  lifespan:\n{_MAX_DURATION}  liveliness: 1\n"
    f"  liveliness_lease_duration:\n{_MAX_DURATION}  avoid_ros_namespace_conventions: false"
)


@dataclass(frozen=True)
class CdrChannel:
    topic: str
    ros_type: str
    frame_id: str
    layout: FixedCdrLayout
    description: str


def _joint(topic: str, position: bool, effort: bool, description: str) -> CdrChannel:
    return CdrChannel(topic, JOINT_STATE, "", joint_state_layout("", JOINT_NAMES, position, False, effort), description)


def _pose(topic: str, description: str) -> CdrChannel:
    return CdrChannel(topic, POSE_STAMPED, FRAME_BASE, pose_stamped_layout(FRAME_BASE), description)


def _wrench(topic: str, frame: str, description: str) -> CdrChannel:
    return CdrChannel(topic, WRENCH_STAMPED, frame, wrench_stamped_layout(frame), description)


JOINT_STATES = _joint("/robot/joint_states", True, True, "measured joint positions (rad) and torques (N m)")
JOINT_COMMANDED = _joint("/robot/joint_commanded", True, False, "KRC total commanded joint positions (rad)")
JOINT_EXTERNAL_TORQUE = _joint("/robot/joint_external_torque", False, True, "KRC estimated external joint torques (N m)")
TCP_POSE_MEASURED = _pose("/robot/tcp_pose/measured", "measured TCP pose in base (m)")
TCP_POSE_COMMANDED = _pose("/robot/tcp_pose/commanded", "KRC total commanded TCP pose in base (m)")
TCP_POSE_SETPOINT = _pose("/robot/tcp_pose/setpoint", "TCP pose setpoint this cycle sent (m)")
WRENCH_KRC_ESTIMATE = _wrench("/robot/wrench/krc_estimate", FRAME_TASK, "KRC external wrench estimate (N, N m)")
WRENCH_SETPOINT = _wrench("/robot/wrench/setpoint", FRAME_TASK, "force/torque setpoint this cycle sent (N, N m)")
FT_RAW = _wrench("/ft/wrench/raw", FRAME_SENSOR, "tared F/T wrench in the sensor frame (cycles with an F/T sample)")
FT_COMPENSATED_SENSOR = _wrench("/ft/wrench/compensated_sensor", FRAME_SENSOR, "tool-load compensated F/T wrench")
FT_COMPENSATED_BASE = _wrench(
    "/ft/wrench/compensated_base", FRAME_BASE, "compensated F/T wrench in base axes, torque about the sensor origin"
)

CDR_CHANNELS = (
    JOINT_STATES,
    JOINT_COMMANDED,
    JOINT_EXTERNAL_TORQUE,
    TCP_POSE_MEASURED,
    TCP_POSE_COMMANDED,
    TCP_POSE_SETPOINT,
    WRENCH_KRC_ESTIMATE,
    WRENCH_SETPOINT,
    FT_RAW,
    FT_COMPENSATED_SENSOR,
    FT_COMPENSATED_BASE,
)
FT_CHANNELS = (FT_RAW, FT_COMPENSATED_SENSOR, FT_COMPENSATED_BASE)  # only cycles with ft_valid


@dataclass(frozen=True)
class JsonChannel:
    topic: str
    schema_name: str
    schema: dict
    description: str


# Per-cycle link state that no ROS type carries, column-wise over up to 100 cycles (one message per sync at most 0.1 s).
LINK_CYCLE_COLUMNS = (
    "cycle",
    "t_host_s",
    "krc_time_s",
    "krc_seq",
    "fri_state",
    "quality",
    "control",
    "mode",
    "power",
    "answer_latency_s",
    "safety_flags",
    "trajectory_id",
    "trajectory_index",
    "ft_valid",
    "ft_saturated",
    "ft_status",
    "ft_counter",
    "ft_t_host_s",
    "setpoint_cart_stiffness",
)

LINK_CYCLES = JsonChannel(
    "/link/cycles",
    "appliance.LinkCycles",
    {
        "type": "object",
        "title": "appliance.LinkCycles",
        "description": "per-cycle link state of up to 100 consecutive cycles, column-wise (units: s, N/m)",
        "properties": {name: {"type": "array"} for name in LINK_CYCLE_COLUMNS},
        "required": list(LINK_CYCLE_COLUMNS),
    },
    "per-cycle link state (cycle counter, KRC sequence and time, quality, mode, latency, safety flags)",
)
LINK_STATISTICS = JsonChannel(
    "/link/statistics",
    "appliance.LinkStatistics",
    {
        "type": "object",
        "title": "appliance.LinkStatistics",
        "properties": {
            "first_cycle": {"type": "integer"},
            "last_cycle": {"type": "integer"},
            "cycles": {"type": "integer"},
            "missing_cycles": {"type": "integer", "description": "gaps in the cycle counter since the previous message"},
            "ring_lost": {"type": "integer", "description": "records the recorder lost to ring overrun"},
            "answer_latency_mean_s": {"type": "number"},
            "answer_latency_max_s": {"type": "number"},
            "quality_min": {"type": "integer"},
            "mode": {"type": "integer"},
            "safety_flags_any": {"type": "integer"},
            "ft_samples": {"type": "integer"},
            "ft_saturated": {"type": "integer"},
        },
    },
    "link statistics over the same cycles as /link/cycles",
)
EVENTS = JsonChannel(
    "/events",
    "appliance.Event",
    {
        "type": "object",
        "title": "appliance.Event",
        "properties": {
            "kind": {"type": "string", "description": "mode_change, operator_entry, annotation, ..."},
            "t_host_s": {"type": "number"},
            "data": {"type": "object"},
        },
        "required": ["kind", "t_host_s", "data"],
    },
    "mode changes (from the cycle records) and events the application reports",
)
JSON_CHANNELS = (LINK_CYCLES, LINK_STATISTICS, EVENTS)
