import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from recorder.mcap_writer import EpisodeWriter
from recorder.reader import EpisodeReadError, load_episode
from recorder.synthetic import synthetic_cycles


@pytest.fixture(scope="module")
def episode_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("reader") / "ep.mcap"
    w = EpisodeWriter(path, {"task": "reader"}, clock_offset_s=1.7e9)
    records = synthetic_cycles(0, 2000, t0_s=100.0)
    for start in range(0, 2000, 250):
        w.write_cycles(records[start : start + 250])
    w.write_event("annotation", 100.5, {"note": "half a second in"})
    w.close()
    return path, records


def test_native_arrays_equal_the_records(episode_file):
    path, r = episode_file
    ep = load_episode(path)
    assert len(ep) == 2000 and ep.rate_hz is None
    np.testing.assert_array_equal(ep.cycle, r["cycle"])
    np.testing.assert_allclose(ep.t_s, r["t_host_s"] - 100.0, atol=1e-12)
    np.testing.assert_array_equal(ep.position_m, r["msr_cart_pos"].reshape(-1, 3, 4)[:, :, 3])
    np.testing.assert_allclose(Rotation.from_quat(ep.quaternion_xyzw).as_matrix(), r["msr_cart_pos"].reshape(-1, 3, 4)[:, :, :3], atol=1e-12)
    np.testing.assert_array_equal(ep.setpoint_wrench, r["setpoint_tcp_ft"][:, [0, 1, 2, 5, 4, 3]])
    np.testing.assert_array_equal(ep.joint_commanded_rad, r["cmd_jnt_pos"])
    np.testing.assert_array_equal(ep.ft_valid, r["ft_valid"] == 1)
    valid = r["ft_valid"] == 1
    # F/T samples sit on the controller clock by their host stamps (synthetic: 0.2 ms before their cycle's
    # measurement arrived, i.e. at controller time cycle - 0.2 ms) and are interpolated at every cycle.
    sample_s = np.flatnonzero(valid) * 1e-3 - 2e-4
    sample_s[0] = 0.0  # stamped before the first cycle: held at the episode's start
    for j in range(6):
        expected = np.interp(ep.krc_t_s, sample_s, r["ft_wrench"][valid][:, j])
        np.testing.assert_allclose(ep.wrench_ft_raw[:, j], expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ep.krc_t_s, np.arange(2000) * 1e-3, atol=1e-12)
    assert ep.cycle_s == 0.001 and ep.controller_cycles == 2000 and not ep.interpolated.any()
    assert [e["kind"] for e in ep.events] == ["mode_change", "annotation"]
    assert ep.events[1]["t_s"] == pytest.approx(0.5)
    assert ep.metadata["episode"]["task"] == "reader"


def test_resampled_to_a_common_clock(episode_file):
    path, r = episode_file
    ep = load_episode(path, rate_hz=250.0)
    assert ep.rate_hz == 250.0 and len(ep) == 500  # 0 .. 1.999 s every 4 ms
    np.testing.assert_allclose(np.diff(ep.krc_t_s), 0.004)
    np.testing.assert_allclose(np.diff(ep.t_s), 0.004)  # the synthetic host clock runs with the controller's
    # On-grid samples coincide with every 4th cycle.
    np.testing.assert_allclose(ep.joint_position_rad, r["msr_jnt_pos"][::4], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(ep.quaternion_xyzw, axis=1), 1.0)
    np.testing.assert_array_equal(ep.cycle, r["cycle"][::4])
    off_grid = load_episode(path, rate_hz=400.0)  # every 2.5 cycles: midpoints interpolate linearly
    mid = 0.5 * (r["msr_jnt_pos"][2] + r["msr_jnt_pos"][3])
    np.testing.assert_allclose(off_grid.joint_position_rad[1], mid, atol=1e-12)


def test_missing_or_foreign_files_raise_clear_errors(tmp_path):
    with pytest.raises(EpisodeReadError, match="no episode file"):
        load_episode(tmp_path / "none.mcap")
    (tmp_path / "junk.mcap").write_bytes(b"not mcap")
    with pytest.raises(EpisodeReadError, match="cannot read MCAP"):
        load_episode(tmp_path / "junk.mcap")


def _jittered_lockstep_cycles(count: int, lost: dict[int, int]) -> np.ndarray:
    """Cycles whose host clock runs apart from the controller's (lockstep: the host stalls at random)
    and whose measurements ``lost[k]`` datagrams were lost before cycle k (the KRC sequence jumps)."""
    r = synthetic_cycles(0, count, t0_s=50.0)
    rng = np.random.default_rng(2)
    r["t_host_s"] = 50.0 + np.cumsum(rng.uniform(0.0002, 0.0025, count))  # 0.2..2.5 ms of host time per cycle
    r["ft_t_host_s"] = r["t_host_s"] - 1e-5
    seq = np.arange(count) + np.cumsum([lost.get(k, 0) for k in range(count)])
    r["krc_seq"] = seq & 0xFFFF
    r["krc_time_s"] = 1000.0 + seq * 0.001
    frames = np.zeros((count, 3, 4))
    frames[:, :, :3] = np.eye(3)
    frames[:, 0, 3] = 0.3 * seq * 0.001  # 0.3 m/s along x on the controller clock
    r["msr_cart_pos"] = frames.reshape(count, 12)
    return r


def test_the_controller_clock_gives_one_row_per_controller_cycle_and_flags_gaps(tmp_path):
    r = _jittered_lockstep_cycles(1500, lost={400: 3, 1000: 1})
    path = tmp_path / "gaps.mcap"
    w = EpisodeWriter(path, {"task": "gaps"}, clock_offset_s=0.0)
    w.write_cycles(r[:700])
    w.write_cycles(r[700:])
    w.close()
    recorded = load_episode(path)
    assert len(recorded) == 1500 and recorded.controller_cycles == 1504
    frames = recorded.on_controller_clock()
    assert len(frames) == 1504  # exactly one per controller cycle, the four lost ones included
    np.testing.assert_allclose(frames.krc_t_s, np.arange(1504) * 1e-3, atol=1e-12)
    assert np.flatnonzero(frames.interpolated).tolist() == [400, 401, 402, 1003]
    # Positions on the controller clock are the robot's: a constant 0.3 m/s, gaps interpolated exactly.
    np.testing.assert_allclose(np.diff(frames.position_m[:, 0]) / 1e-3, 0.3, rtol=1e-9)
    # The host time of each frame is kept (interpolated inside the gap) and is increasing.
    assert np.all(np.diff(frames.t_s) > 0)
    np.testing.assert_allclose(frames.t_s[~frames.interpolated], recorded.t_s, atol=1e-12)
    # Resampled from the controller clock at 100 Hz: a frame every 10 controller cycles.
    at_100 = recorded.on_controller_clock(100.0)
    assert len(at_100) == 151 and at_100.interpolated.sum() == 1  # frame 40 (cycle 400) fell into the gap
    np.testing.assert_allclose(np.diff(at_100.position_m[:, 0]) / 0.01, 0.3, rtol=1e-9)
    # The host clock's receive times would have given a wrong speed.
    host_speed = np.diff(recorded.position_m[:, 0]) / np.diff(recorded.t_s)
    assert host_speed.max() > 1.0
