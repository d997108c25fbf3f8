"""Replay of one simulated skill-task rollout to an MCAP file for Foxglove / ros2 bag.

The rollout is re-simulated from its request (it is deterministic) and written with the
recorder's ROS 2 CDR channels: /robot/joint_states (measured positions and velocities),
/robot/joint_commanded (the position law's setpoints), /task/ball_pose and /task/tool_pose
(geometry_msgs/PoseStamped in the base frame) at 1 kHz, stamped from `start_time_ns` on,
with the request and the outcome as MCAP metadata.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from mcap.well_known import MessageEncoding, Profile, SchemaEncoding

from appliance.trials.skill_tasks import RolloutRequest, simulate
from recorder import channels as ch
from recorder.mcap_file import BlockMcapWriter
from recorder.ros2_types import (JOINT_STATE_MSGDEF, POSE_STAMPED_MSGDEF, joint_state_layout,
                                 pose_stamped_layout, split_stamp)

JOINT_STATES = "/robot/joint_states"
JOINT_COMMANDED = "/robot/joint_commanded"
BALL_POSE = "/task/ball_pose"
TOOL_POSE = "/task/tool_pose"
_JOINTS_MEASURED = joint_state_layout("", ch.JOINT_NAMES, True, True, False)
_JOINTS_COMMANDED = joint_state_layout("", ch.JOINT_NAMES, True, False, False)
_POSE = pose_stamped_layout(ch.FRAME_BASE)


def _tool_pose(trace) -> tuple[np.ndarray, np.ndarray]:
    """Tool position (T, 3) and orientation xyzw (T, 4): the cup's rim centre and axis, or
    the basket's rim centre (fixed)."""
    if hasattr(trace, "rim_position"):
        axis = trace.cup_axis / np.linalg.norm(trace.cup_axis, axis=1, keepdims=True)
        # the shortest rotation taking z to the cup axis a: (z x a, 1 + z.a), normalised
        quaternion = np.column_stack([-axis[:, 1], axis[:, 0], np.zeros(len(axis)), 1.0 + axis[:, 2]])
        quaternion /= np.linalg.norm(quaternion, axis=1, keepdims=True)
        return trace.rim_position, quaternion
    n = len(trace.times)
    return np.repeat(trace.rim_centre[None, :], n, axis=0), np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))


def write_rollout_mcap(path: str | Path, request: RolloutRequest, start_time_ns: int = 0,
                       outcome: dict | None = None) -> Path:
    """Simulate `request` and write its replay to `path` (refuses to overwrite)."""
    target = Path(path)
    if target.exists():
        raise FileExistsError(f"{target} already exists")
    trace, result = simulate(request)
    stamps = start_time_ns + np.rint(trace.times * 1e9).astype(np.int64)
    sequence = np.arange(len(stamps), dtype=np.uint32)
    target.parent.mkdir(parents=True, exist_ok=True)
    with open(target, "wb") as stream:
        writer = BlockMcapWriter(stream, profile=Profile.ROS2, library="skill-appliance rollout replay")
        joint_schema = writer.register_schema(ch.JOINT_STATE, SchemaEncoding.ROS2, JOINT_STATE_MSGDEF.encode())
        pose_schema = writer.register_schema(ch.POSE_STAMPED, SchemaEncoding.ROS2, POSE_STAMPED_MSGDEF.encode())
        qos = {"offered_qos_profiles": ch.OFFERED_QOS_PROFILES}

        def emit(topic, schema, layout, fill):
            channel = writer.register_channel(topic, MessageEncoding.CDR, schema, qos)
            raw, fields = layout.new_batch(len(stamps))
            fields["sec"], fields["nanosec"] = split_stamp(stamps)
            fill(fields)
            writer.add_message_block(channel, stamps, sequence, raw)

        def measured(f):
            f["position"], f["velocity"] = trace.q, trace.qd

        def commanded(f):
            f["position"] = trace.setpoints

        def ball(f):
            f["position"] = trace.ball_position
            f["orientation"] = trace.ball_quaternion[:, [1, 2, 3, 0]]   # MuJoCo wxyz -> ROS xyzw

        tool_position, tool_orientation = _tool_pose(trace)

        def tool(f):
            f["position"], f["orientation"] = tool_position, tool_orientation

        emit(JOINT_STATES, joint_schema, _JOINTS_MEASURED, measured)
        emit(JOINT_COMMANDED, joint_schema, _JOINTS_COMMANDED, commanded)
        emit(BALL_POSE, pose_schema, _POSE, ball)
        emit(TOOL_POSE, pose_schema, _POSE, tool)
        parameter = np.atleast_1d(np.asarray(request.parameter, dtype=float)).tolist()
        writer.add_metadata("rollout", {
            "task": request.task, "parameter_cm": json.dumps(parameter), "environment": str(request.environment),
            "density_kg_m3": "" if request.density_kg_m3 is None else repr(request.density_kg_m3),
            "seed": str(request.seed), "weights": json.dumps(np.asarray(request.weights).tolist()),
            "reward": repr(float(result.reward)), "success": str(bool(result.success)).lower(),
            "outcome": json.dumps(outcome or {}, default=float)})
        writer.finish()
    return target
