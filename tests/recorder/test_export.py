"""Export round trips: LeRobot v3.0 read back with pyarrow matches the recording sample for sample."""
import json

import h5py
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from recorder.export import ExportError, export_episodes
from recorder.export.lerobot import features
from recorder.mcap_writer import EpisodeWriter
from recorder.reader import load_episode
from recorder.synthetic import synthetic_cycles


@pytest.fixture(scope="module")
def lerobot_dir(live_recording, tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "lerobot"
    calls = []
    export_episodes([live_recording.path], out, "lerobot", progress=lambda fraction, message: calls.append((fraction, message)))
    fractions = [f for f, _ in calls]
    assert fractions == sorted(fractions) and fractions[0] == 0.0 and calls[-1] == (1.0, "done")
    assert all(isinstance(m, str) for _, m in calls)
    return out


def test_lerobot_matches_recording_sample_for_sample(live_recording, lerobot_dir):
    ep = load_episode(live_recording.path)  # native cycles, synthetic clock is exactly 1 kHz, nothing lost
    table = pq.read_table(lerobot_dir / "data/chunk-000/file-000.parquet")
    assert table.num_rows == len(ep) == ep.controller_cycles
    state = np.stack(table.column("observation.state").to_numpy(zero_copy_only=False))
    action = np.stack(table.column("action").to_numpy(zero_copy_only=False))
    expected_state = np.concatenate((ep.position_m, ep.quaternion_xyzw, ep.wrench_ft_filtered_base), axis=1).astype(np.float32)
    np.testing.assert_allclose(state, expected_state, rtol=0, atol=2e-6)
    # A demonstration's action is the demonstrator's: the next frame's measured pose and force.
    np.testing.assert_array_equal(action[:-1], state[1:])
    np.testing.assert_array_equal(action[-1], state[-1])
    assert not np.allclose(action[:-1], state[:-1])
    np.testing.assert_allclose(table.column("host_time_s").to_numpy(), ep.t0_host_s + ep.t_s, atol=1e-9)
    np.testing.assert_array_equal(table.column("link_cycle").to_numpy(), ep.cycle)
    assert not table.column("interpolated").to_numpy().any()
    np.testing.assert_array_equal(table.column("frame_index").to_numpy(), np.arange(len(ep)))
    np.testing.assert_array_equal(table.column("index").to_numpy(), np.arange(len(ep)))
    np.testing.assert_allclose(table.column("timestamp").to_numpy(), np.arange(len(ep)) / 1000.0, atol=1e-5)
    assert set(table.column("episode_index").to_numpy().tolist()) == {0}


def test_lerobot_layout_is_pinned(lerobot_dir):
    info = json.loads((lerobot_dir / "meta/info.json").read_text())
    assert sorted(info) == sorted(
        [
            "codebase_version", "robot_type", "total_episodes", "total_frames", "total_tasks", "chunks_size",
            "data_files_size_in_mb", "video_files_size_in_mb", "fps", "splits", "data_path", "video_path", "features",
        ]
    )
    assert info["codebase_version"] == "v3.0" and info["fps"] == 1000 and info["total_episodes"] == 1 and info["total_tasks"] == 1
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert info["features"] == features()
    assert info["features"]["observation.state"]["shape"] == [13] and info["features"]["action"]["shape"] == [13]

    data = pq.read_schema(lerobot_dir / "data/chunk-000/file-000.parquet")
    assert data.names == ["observation.state", "action", "timestamp", "frame_index", "episode_index", "index", "task_index",
                          "host_time_s", "link_cycle", "interpolated"]
    assert data.field("observation.state").type == pa.list_(pa.float32(), 13)
    assert data.field("action").type == pa.list_(pa.float32(), 13)
    assert data.field("timestamp").type == pa.float32()
    for name in ("frame_index", "episode_index", "index", "task_index", "link_cycle"):
        assert data.field(name).type == pa.int64()
    assert data.field("host_time_s").type == pa.float64() and data.field("interpolated").type == pa.bool_()
    assert "measured_next" in info["features"]["action"]["info"]["action_sources"]
    assert info["total_frames"] == pq.read_metadata(lerobot_dir / "data/chunk-000/file-000.parquet").num_rows

    episodes = pq.read_table(lerobot_dir / "meta/episodes/chunk-000/file-000.parquet")
    for name in ("episode_index", "tasks", "length", "data/chunk_index", "data/file_index", "dataset_from_index",
                 "dataset_to_index", "meta/episodes/chunk_index", "meta/episodes/file_index",
                 "stats/observation.state/mean", "stats/action/std", "stats/action/q01", "stats/action/q99",
                 "stats/timestamp/q50", "action_source"):
        assert name in episodes.column_names
    row = episodes.to_pylist()[0]
    assert row["action_source"] == "measured_next"
    assert row["tasks"] == ["planing"] and row["dataset_to_index"] - row["dataset_from_index"] == row["length"] == info["total_frames"]

    tasks = pq.read_table(lerobot_dir / "meta/tasks.parquet")
    assert tasks.column("task").to_pylist() == ["planing"] and tasks.column("task_index").to_pylist() == [0]
    pandas_md = json.loads(tasks.schema.metadata[b"pandas"])
    assert pandas_md["index_columns"] == ["task"]  # the pitfall: without it the loader returns integers

    stats = json.loads((lerobot_dir / "meta/stats.json").read_text())
    assert set(stats) == set(features()) and len(stats["observation.state"]["mean"]) == 13
    for feature in stats.values():  # what QUANTILES / QUANTILE10 normalisation needs
        assert set(feature) == {"min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"}
    # One episode: the dataset statistics are the episode's.
    assert stats["action"]["q99"] == row["stats/action/q99"] and stats["timestamp"]["count"] == [info["total_frames"]]

    side = json.loads((lerobot_dir / "meta/appliance.json").read_text())
    assert side["episodes"][0]["calibration_file"] == "/lab/cal/ft-2026-12-01.json"
    assert side["episodes"][0]["policy_parameters"] == {"n_basis": 14}
    assert side["episodes"][0]["recording"]["compensation"]


@pytest.fixture(scope="module")
def two_short_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("short")
    cal = d / "cal.json"
    cal.write_text('{"mass_kg": 0.4}')
    paths = []
    for i, task in enumerate(("planing", "polishing")):
        p = d / f"ep{i}.mcap"
        w = EpisodeWriter(p, {"task": task, "calibration_file": str(cal), "kind": ("demonstration", "rollout")[i]},
                          clock_offset_s=1.7e9)
        w.write_cycles(synthetic_cycles(0, 500 + 100 * i))
        w.close()
        paths.append(p)
    return paths


def test_lerobot_two_episodes_two_tasks(two_short_files, tmp_path):
    out = export_episodes(two_short_files, tmp_path / "ds", "lerobot", fps=100)
    info = json.loads((out / "meta/info.json").read_text())
    assert (info["total_episodes"], info["total_tasks"], info["fps"]) == (2, 2, 100)
    assert info["total_frames"] == 50 + 60
    episodes = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [(e["dataset_from_index"], e["dataset_to_index"]) for e in episodes] == [(0, 50), (50, 110)]
    data = pq.read_table(out / "data/chunk-000/file-000.parquet")
    task_of_row = data.column("task_index").to_numpy()
    tasks = pq.read_table(out / "meta/tasks.parquet").column("task").to_pylist()
    assert [tasks[t] for t in task_of_row[[0, 60]]] == ["planing", "polishing"]
    assert (out / "meta/calibration/cal.json").read_text() == '{"mass_kg": 0.4}'
    assert [e["action_source"] for e in episodes] == ["measured_next", "commanded"]
    # Statistics over two episodes fold as LeRobot's do: quantiles are the count-weighted mean of the episodes'.
    stats = json.loads((out / "meta/stats.json").read_text())
    q = (50 * np.array(episodes[0]["stats/action/q01"]) + 60 * np.array(episodes[1]["stats/action/q01"])) / 110
    np.testing.assert_allclose(stats["action"]["q01"], q, rtol=1e-12)
    assert stats["action"]["count"] == [110]


def test_hdf5_export(two_short_files, tmp_path):
    path = export_episodes(two_short_files, tmp_path / "h5", "hdf5")
    ep = load_episode(two_short_files[1])
    with h5py.File(path) as f:
        demo = f["data/demo_1"]
        assert demo.attrs["num_samples"] == 600 and f["data"].attrs["total"] == 1100
        np.testing.assert_allclose(demo["obs/eef_pos"][:], ep.position_m, atol=1e-12)
        assert demo["actions"].shape == (600, 13) and demo["dones"][-1] == 1
        assert demo.attrs["action_source"] == "commanded"
        # A rollout's action: the pose setpoint in effect at the next frame (sent one cycle before it).
        np.testing.assert_allclose(demo["actions"][:-1, :3], ep.setpoint_position_m[:-1], atol=1e-12)
        np.testing.assert_allclose(demo["timestamps"][:], np.arange(600) / 1000.0)
        np.testing.assert_allclose(demo["host_time_s"][:], ep.t0_host_s + ep.t_s, atol=1e-9)
        assert json.loads(f["meta"][()])["episodes"][1]["task"] == "polishing"


def test_csv_export(two_short_files, tmp_path):
    out = export_episodes(two_short_files, tmp_path / "csv", "csv")
    lines = (out / "episode-0000.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert header[:7] == ["t_s", "host_time_s", "cycle", "mode", "interpolated", "ft_valid", "pos_x_m"] and len(lines) == 501
    ep = load_episode(two_short_files[0])
    row = lines[11].split(",")
    assert float(row[header.index("ft_base_fz_n")]) == pytest.approx(ep.wrench_ft_filtered_base[10, 2], abs=1e-12)
    assert float(row[header.index("ft_base_unfiltered_fz_n")]) == pytest.approx(ep.wrench_ft_base[10, 2], abs=1e-12)
    assert float(row[header.index("t_s")]) == pytest.approx(0.010, abs=1e-12)
    assert float(row[header.index("action_x_m")]) == pytest.approx(ep.position_m[11, 0], abs=1e-12)
    assert json.loads((out / "episode-0001.json").read_text())["task"] == "polishing"


def test_export_refuses_bad_requests(two_short_files, tmp_path):
    with pytest.raises(ExportError, match="unknown export format"):
        export_episodes(two_short_files, tmp_path / "x", "parquet")
    with pytest.raises(ExportError, match="no episodes"):
        export_episodes([], tmp_path / "y", "csv")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "f").write_text("")
    with pytest.raises(ExportError, match="not empty"):
        export_episodes(two_short_files, tmp_path / "full", "csv")
