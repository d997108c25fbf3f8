"""30 s of synthetic 1 kHz cycles recorded live: continuity, channels, ROS 2 decoding, metadata."""
import json

import pytest
import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from recorder import channels as ch
from recorder.synthetic import synthetic_cycles

from .conftest import LIVE_SECONDS


def _topic_sequences(path):
    seqs = {}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            seqs.setdefault(channel.topic, []).append(message.sequence)
    return {t: np.sort(np.array(s)) for t, s in seqs.items()}


def test_every_cycle_present(live_recording):
    seqs = _topic_sequences(live_recording.path)
    cycles = seqs[ch.JOINT_STATES.topic]
    n = len(cycles)
    assert n >= (LIVE_SECONDS - 0.5) * 1000, f"only {n} cycles in {LIVE_SECONDS} s"
    np.testing.assert_array_equal(cycles, np.arange(cycles[0], cycles[0] + n))  # sequence continuity
    for channel in ch.CDR_CHANNELS:
        got = seqs[channel.topic]
        if channel in ch.FT_CHANNELS:  # synthetic F/T misses every 10th cycle
            np.testing.assert_array_equal(got, cycles[cycles % 10 != 9])
        else:
            np.testing.assert_array_equal(got, cycles)
    st = live_recording.status
    assert st.cycles == n and st.missing_cycles == 0 and st.ring_lost == 0 and st.error is None


def test_all_channels_and_schemas_declared(live_recording):
    with open(live_recording.path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        header = reader.get_header()
    assert header.profile == "ros2"
    topics = {c.topic: c for c in summary.channels.values()}
    assert set(topics) == {c.topic for c in ch.CDR_CHANNELS} | {c.topic for c in ch.MESSAGE_CHANNELS}
    for c in (*ch.CDR_CHANNELS, *ch.MESSAGE_CHANNELS):  # no JSON channel: every one is ROS 2 CDR
        channel = topics[c.topic]
        schema = summary.schemas[channel.schema_id]
        assert (channel.message_encoding, schema.encoding, schema.name) == ("cdr", "ros2msg", c.ros_type)
        assert schema.data.decode() == ch.MSGDEFS[c.ros_type]
        assert "reliability" in channel.metadata["offered_qos_profiles"]


def test_decoded_messages_match_the_source_records(live_recording):
    """Decode the first 2 s of every channel with mcap_ros2's DecoderFactory and compare with the source."""
    with open(live_recording.path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        start = reader.get_summary().statistics.message_start_time
        decoded = {}
        for _, channel, message, msg in reader.iter_decoded_messages(ending_before=start + 2_000_000_000):
            decoded.setdefault(channel.topic, []).append((message.sequence, msg))
    first_cycle = decoded[ch.JOINT_STATES.topic][0][0]
    source = synthetic_cycles(first_cycle, 2000, t0_s=live_recording.t_start_s)
    by_cycle = {int(r["cycle"]): r for r in source}
    clock_offset_s = live_recording_clock(live_recording)

    for seq, msg in decoded[ch.JOINT_STATES.topic][:50]:
        r = by_cycle[seq]
        assert msg.name == list(ch.JOINT_NAMES)
        np.testing.assert_array_equal(msg.position, r["msr_jnt_pos"])
        np.testing.assert_array_equal(msg.effort, r["msr_jnt_trq"])
    for seq, msg in decoded[ch.TCP_POSE_MEASURED.topic][:50]:
        r = by_cycle[seq]
        R = r["msr_cart_pos"].reshape(3, 4)[:, :3]
        p = msg.pose.position
        np.testing.assert_array_equal([p.x, p.y, p.z], r["msr_cart_pos"].reshape(3, 4)[:, 3])
        q = msg.pose.orientation
        x, y, z, w = q.x, q.y, q.z, q.w
        R_q = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )
        np.testing.assert_allclose(R_q, R, atol=1e-12)
        assert msg.header.frame_id == "base"
        stamp_s = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        assert abs(stamp_s - (r["t_host_s"] + clock_offset_s)) < 2e-6
    for seq, msg in decoded[ch.WRENCH_KRC_ESTIMATE.topic][:20]:
        fri = by_cycle[seq]["est_ext_tcp_ft"]
        f, t = msg.wrench.force, msg.wrench.torque
        np.testing.assert_array_equal([f.x, f.y, f.z, t.x, t.y, t.z], fri[[0, 1, 2, 5, 4, 3]])
        assert msg.header.frame_id == "tcp"
    for seq, msg in decoded[ch.FT_RAW.topic][:20]:
        w = by_cycle[seq]["ft_wrench"]
        f, t = msg.wrench.force, msg.wrench.torque
        np.testing.assert_array_equal([f.x, f.y, f.z, t.x, t.y, t.z], w)
    for seq, msg in decoded[ch.LINK_CYCLES.topic][:50]:
        r = by_cycle[seq]
        assert (msg.cycle, msg.krc_seq, msg.mode, msg.quality, bool(msg.ft_valid)) == (
            seq, r["krc_seq"], r["mode"], r["quality"], bool(r["ft_valid"]))
        assert (msg.t_host_s, msg.krc_time_s, msg.ft_t_host_s) == (r["t_host_s"], r["krc_time_s"], r["ft_t_host_s"])
        assert msg.controller_time_s == (seq - first_cycle) * 0.001  # synthetic: no lost measurement
        np.testing.assert_array_equal(msg.setpoint_cart_stiffness, r["setpoint_cart_stiffness"])
    events = [m for _, m in decoded[ch.EVENTS.topic]]
    assert events[0].kind == "mode_change" and {v.key: v.value for v in events[0].values}["to"] == "2"
    assert any(e.kind == "operator_entry" and {v.key: v.value for v in e.values}["chip_weight"] == "1.8" for e in events)
    statistics = decoded[ch.LINK_STATISTICS.topic][0][1].status[0]
    values = {v.key: v.value for v in statistics.values}
    assert statistics.name == "appliance/link" and statistics.level == 0 and 1000 <= int(values["cycles"]) < 1000 + 2000
    assert abs(float(values["clock_drift_ppm"])) < 1.0 and float(values["clock_jitter_s"]) < 1e-6


def live_recording_clock(live_recording) -> float:
    with open(live_recording.path, "rb") as f:
        md = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    return float(md["recording"]["clock_offset_s"])


def test_episode_metadata_in_file(live_recording):
    with open(live_recording.path, "rb") as f:
        md = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    episode = md["episode"]
    assert episode["operator"] == "tester" and episode["task"] == "planing" and episode["board"] == "oak-1"
    assert episode["kind"] == "demonstration" and episode["episode_id"] == str(live_recording.episode_id)
    assert episode["calibration_file"] == "/lab/cal/ft-2026-12-01.json"
    assert json.loads(episode["policy_parameters"]) == {"n_basis": 14}
    assert episode["software_version"] and episode["started_at_utc"].endswith("+00:00")
    assert json.loads(md["recording"]["compensation"])["kind"] == "bias_only"  # no calibration given
    assert json.loads(md["recording"]["ft_filter"])["bandwidth_hz"] == 20.0 and episode["calibration_id"] == "ft-2026-12-01"
    end = md["episode_end"]
    assert end["label"] == "live" and int(end["cycles"]) == live_recording.status.cycles and end["missing_cycles"] == "0"


def test_store_row_completed(live_recording):
    row = live_recording.store.get_episode(live_recording.episode_id)
    assert row.status == "complete" and row.cycles == live_recording.status.cycles
    assert row.path == str(live_recording.path) and row.task == "planing"


@pytest.mark.slow  # a timed figure: bench_recorder measures it in make bench; this runs in make soak
def test_recorder_cpu_share_at_1khz(live_recording):
    share = live_recording.status.thread_cpu_s / LIVE_SECONDS
    assert share < 0.10, f"recorder thread used {share:.1%} of a core"
