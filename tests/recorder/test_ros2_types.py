"""The fixed-layout CDR encoders produce exactly what mcap_ros2's generic encoder produces."""
import numpy as np
import pytest
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic

from recorder import channels as ch
from recorder.ros2_types import FixedCdrLayout, split_stamp


def _reference_bytes(channel: ch.CdrChannel, values: dict) -> bytes:
    short_type = channel.ros_type.replace("/msg/", "/")
    encoder = serialize_dynamic(short_type, ch.MSGDEFS[channel.ros_type])[short_type]
    return encoder(values)


def _fill(layout: FixedCdrLayout, sec: int, nanosec: int, fields: dict) -> bytes:
    raw, view = layout.new_batch(1)
    view["sec"], view["nanosec"] = sec, nanosec
    for name, value in fields.items():
        view[name] = value
    return raw.tobytes()


@pytest.mark.parametrize("channel", [c for c in ch.CDR_CHANNELS if c.ros_type == ch.POSE_STAMPED], ids=lambda c: c.topic)
def test_pose_stamped_bytes_match_mcap_ros2(channel):
    ours = _fill(channel.layout, 1_700_000_123, 456_789, {"position": [0.5, -0.25, 0.125], "orientation": [0.1, 0.2, 0.3, 0.9]})
    reference = _reference_bytes(
        channel,
        {
            "header": {"stamp": {"sec": 1_700_000_123, "nanosec": 456_789}, "frame_id": channel.frame_id},
            "pose": {"position": {"x": 0.5, "y": -0.25, "z": 0.125}, "orientation": {"x": 0.1, "y": 0.2, "z": 0.3, "w": 0.9}},
        },
    )
    assert ours == reference


@pytest.mark.parametrize("channel", [c for c in ch.CDR_CHANNELS if c.ros_type == ch.WRENCH_STAMPED], ids=lambda c: c.topic)
def test_wrench_stamped_bytes_match_mcap_ros2(channel):
    ours = _fill(channel.layout, 7, 999_999_999, {"force": [1.0, 2.0, -3.0], "torque": [0.1, -0.2, 0.3]})
    reference = _reference_bytes(
        channel,
        {
            "header": {"stamp": {"sec": 7, "nanosec": 999_999_999}, "frame_id": channel.frame_id},
            "wrench": {"force": {"x": 1.0, "y": 2.0, "z": -3.0}, "torque": {"x": 0.1, "y": -0.2, "z": 0.3}},
        },
    )
    assert ours == reference


@pytest.mark.parametrize("channel", [c for c in ch.CDR_CHANNELS if c.ros_type == ch.JOINT_STATE], ids=lambda c: c.topic)
def test_joint_state_bytes_match_mcap_ros2(channel):
    names = channel.layout.dtype.names
    q = np.linspace(-1.0, 1.0, 7)
    tau = np.linspace(10.0, 16.0, 7)
    ours = _fill(channel.layout, 3, 4, {k: v for k, v in (("position", q), ("effort", tau)) if k in names})
    reference = _reference_bytes(
        channel,
        {
            "header": {"stamp": {"sec": 3, "nanosec": 4}, "frame_id": ""},
            "name": list(ch.JOINT_NAMES),
            "position": q.tolist() if "position" in names else [],
            "velocity": [],
            "effort": tau.tolist() if "effort" in names else [],
        },
    )
    assert ours == reference


def test_batch_decodes_with_mcap_ros2_decoder():
    layout = ch.TCP_POSE_MEASURED.layout
    raw, view = layout.new_batch(3)
    view["sec"] = [1, 2, 3]
    view["position"] = np.arange(9.0).reshape(3, 3)
    view["orientation"] = [0.0, 0.0, 0.0, 1.0]
    decode = generate_dynamic("geometry_msgs/PoseStamped", ch.MSGDEFS[ch.POSE_STAMPED])["geometry_msgs/PoseStamped"]
    blob = raw.tobytes()
    messages = [decode(blob[i * layout.size : (i + 1) * layout.size]) for i in range(3)]
    assert [m.header.stamp.sec for m in messages] == [1, 2, 3]
    assert [m.pose.position.y for m in messages] == [1.0, 4.0, 7.0]
    assert messages[2].header.frame_id == "base"
    back = layout.decode_batch(blob)
    np.testing.assert_array_equal(back["position"], np.arange(9.0).reshape(3, 3))


def test_decode_batch_rejects_partial_message():
    with pytest.raises(ValueError, match="whole number"):
        ch.FT_RAW.layout.decode_batch(bytes(ch.FT_RAW.layout.size + 1))


def test_split_stamp():
    sec, nsec = split_stamp(np.array([1_700_000_000_123_456_789, 5]))
    assert sec.tolist() == [1_700_000_000, 0] and nsec.tolist() == [123_456_789, 5]
