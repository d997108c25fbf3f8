"""The recorder's channel list: topic, ROS 2 type, frame and CDR layout of every stream.

Every channel is ROS 2 CDR (profile ros2, schema encoding ros2msg): standard
types where they fit, the appliance's own ``appliance_msgs/msg/...`` types
where none does. Per-cycle streams have a fixed layout; their MCAP
``sequence`` is the link cycle counter modulo 2**32 (the reader aligns by it),
their ``log_time`` the cycle's host time on the Unix clock. Low-rate streams
(link diagnostics, events) are variable-size messages.
"""
from __future__ import annotations

from dataclasses import dataclass

from recorder.ros2_types import (
    DIAGNOSTIC_ARRAY_MSGDEF,
    EVENT_MSGDEF,
    JOINT_STATE_MSGDEF,
    LINK_CYCLE_MSGDEF,
    POSE_STAMPED_MSGDEF,
    WRENCH_STAMPED_MSGDEF,
    FixedCdrLayout,
    joint_state_layout,
    link_cycle_layout,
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
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
LINK_CYCLE = "appliance_msgs/msg/LinkCycle"
EVENT = "appliance_msgs/msg/Event"

MSGDEFS = {
    JOINT_STATE: JOINT_STATE_MSGDEF,
    POSE_STAMPED: POSE_STAMPED_MSGDEF,
    WRENCH_STAMPED: WRENCH_STAMPED_MSGDEF,
    DIAGNOSTIC_ARRAY: DIAGNOSTIC_ARRAY_MSGDEF,
    LINK_CYCLE: LINK_CYCLE_MSGDEF,
    EVENT: EVENT_MSGDEF,
}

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
FT_FILTERED = _wrench("/ft/wrench/filtered", FRAME_SENSOR, "compensated F/T wrench, Kalman filtered (calibration.filters)")
FT_FILTERED_BASE = _wrench(
    "/ft/wrench/filtered_base", FRAME_BASE, "the filtered wrench in base axes, torque about the sensor origin"
)

# Per-cycle link state that no standard ROS type carries (appliance_msgs/msg/LinkCycle), one message per cycle.
LINK_CYCLES = CdrChannel(
    "/link/cycles", LINK_CYCLE, "", link_cycle_layout(),
    "per-cycle link state (cycle counter, both clocks, KRC sequence, quality, mode, latency, safety flags, F/T status)",
)

CDR_CHANNELS = (
    LINK_CYCLES,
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
    FT_FILTERED,
    FT_FILTERED_BASE,
)
FT_CHANNELS = (FT_RAW, FT_COMPENSATED_SENSOR, FT_COMPENSATED_BASE, FT_FILTERED, FT_FILTERED_BASE)  # only cycles with ft_valid


@dataclass(frozen=True)
class MessageChannel:
    """A low-rate channel of variable-size messages (written one by one)."""

    topic: str
    ros_type: str
    description: str


LINK_STATISTICS = MessageChannel(
    "/link/statistics", DIAGNOSTIC_ARRAY,
    "link statistics (cycles, gaps, latency, quality, F/T samples, host/controller clock fit) at every sync",
)
EVENTS = MessageChannel("/events", EVENT, "mode changes (from the cycle records) and events the application reports")
MESSAGE_CHANNELS = (LINK_STATISTICS, EVENTS)
