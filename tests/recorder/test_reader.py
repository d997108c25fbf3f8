import numpy as np
import pytest

from recorder.conversion import quaternion_xyzw_to_rotation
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
    np.testing.assert_allclose(quaternion_xyzw_to_rotation(ep.quaternion_xyzw), r["msr_cart_pos"].reshape(-1, 3, 4)[:, :, :3], atol=1e-12)
    np.testing.assert_array_equal(ep.setpoint_wrench, r["setpoint_tcp_ft"][:, [0, 1, 2, 5, 4, 3]])
    np.testing.assert_array_equal(ep.joint_commanded_rad, r["cmd_jnt_pos"])
    np.testing.assert_array_equal(ep.ft_valid, r["ft_valid"] == 1)
    valid = r["ft_valid"] == 1
    np.testing.assert_array_equal(ep.wrench_ft_raw[valid], r["ft_wrench"][valid])
    # Cycles without an F/T sample get the linear interpolation of their neighbours.
    k = np.flatnonzero(~valid)[3]
    np.testing.assert_allclose(ep.wrench_ft_raw[k], 0.5 * (r["ft_wrench"][k - 1] + r["ft_wrench"][k + 1]))
    assert [e["kind"] for e in ep.events] == ["mode_change", "annotation"]
    assert ep.events[1]["t_s"] == pytest.approx(0.5)
    assert ep.metadata["episode"]["task"] == "reader"


def test_resampled_to_a_common_clock(episode_file):
    path, r = episode_file
    ep = load_episode(path, rate_hz=250.0)
    assert ep.rate_hz == 250.0 and len(ep) == 500  # 0 .. 1.999 s every 4 ms
    np.testing.assert_allclose(np.diff(ep.t_s), 0.004)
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
