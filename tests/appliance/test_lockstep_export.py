"""A scripted demonstration and a rollout recorded by the real appliance over FRI/CAN in the lockstep
emulator: the LeRobot export has one frame per controller cycle and the robot's speed, and both
recordings open in rosbags with every message decoding."""
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from appliance.service import Appliance
from drivers.fri.trajectory import point_to_point
from recorder.export import export_episodes
from recorder.reader import load_episode


def _decode_all(path: str) -> dict[str, int]:
    counts: dict[str, int] = {}
    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
    return counts


@pytest.fixture(scope="module")
def app(tmp_path_factory, free_ports_config):
    with Appliance(free_ports_config, tmp_path_factory.mktemp("data"), lockstep=True) as a:
        a.set_mode("hold")
        a.wait_connected(30)
        a.tare()
        yield a


@pytest.fixture(scope="module")
def demonstration(app):
    info = app.run_scripted_demonstrator("B", seed=1, task="planing-scripted")
    return info, load_episode(info.path)


def test_the_scripted_demonstration_keeps_its_task(app, demonstration):
    info, ep = demonstration
    assert info.task == "planing-scripted" and ep.metadata["episode"]["task"] == "planing-scripted"


def test_the_lockstep_export_has_one_frame_per_controller_cycle_at_the_robot_speed(app, demonstration, tmp_path):
    info, ep = demonstration
    out = export_episodes([Path(info.path)], tmp_path / "lerobot", "lerobot")
    data = pq.read_table(out / "data/chunk-000/file-000.parquet")
    assert data.num_rows == ep.controller_cycles  # exactly one frame per controller cycle
    interpolated = data.column("interpolated").to_numpy()
    assert interpolated.sum() == ep.controller_cycles - len(ep)  # only lost measurements are filled in, flagged
    state = np.stack(data.column("observation.state").to_numpy(zero_copy_only=False)).astype(float)
    fps = 1.0 / ep.cycle_s
    speed = np.linalg.norm(np.diff(state[:, :3], axis=0), axis=1) * fps
    limit = app.config.limits.max_speed_m_s
    assert speed.max() > 0.2  # it is a planing stroke, not a standstill
    assert speed.max() <= limit, f"exported speed {speed.max():.3f} m/s beyond the {limit} m/s limit"
    # The host's receive clock runs apart from the robot's in lockstep: its speeds would be wrong.
    host_speed = np.linalg.norm(np.diff(ep.position_m, axis=0), axis=1) / np.maximum(np.diff(ep.t_s), 1e-9)
    print(f"\nlockstep demonstration: {ep.controller_cycles} controller cycles, {len(ep)} recorded, "
          f"speed max {speed.max():.3f} m/s on the controller clock, {host_speed.max():.3f} m/s on the host's")
    host = data.column("host_time_s").to_numpy()
    assert np.all(np.diff(host) >= 0) and host[0] == pytest.approx(ep.t0_host_s)


def test_demonstration_and_rollout_open_in_rosbags(app, demonstration):
    info, ep = demonstration
    counts = _decode_all(info.path)
    assert counts["/link/cycles"] == len(ep) and counts["/ft/wrench/filtered"] == int(ep.ft_valid.sum())
    assert counts["/events"] >= 1 and counts["/link/statistics"] >= 1

    app.set_mode("hold")
    app.wait_connected()
    status = app.client.status()
    start = np.eye(4)
    start[:3, :] = np.asarray(status.msr_cart_pos).reshape(3, 4)
    goal = start.copy()
    goal[2, 3] += 0.02
    episode_id = app.start_recording("lift", "lift-test", "A", kind="rollout")
    try:
        app.execute(point_to_point(start, goal, 0.5))
    finally:
        rollout = app.stop_recording()
    assert rollout.episode_id == episode_id and rollout.kind == "rollout"
    counts = _decode_all(rollout.path)
    recorded = load_episode(rollout.path)
    assert counts["/link/cycles"] == len(recorded) and counts["/robot/tcp_pose/setpoint"] == len(recorded)
    assert recorded.metadata["episode"]["kind"] == "rollout"
