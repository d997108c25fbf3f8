"""Export to a LeRobot dataset, codebase version v3.0, written with pyarrow alone.

Frames are on the controller clock (see :mod:`recorder.export.common`):
``timestamp = frame_index / fps`` is controller time; ``host_time_s`` the
host's monotonic time of the frame, ``link_cycle`` the link cycle held,
``interpolated`` marks frames inside a controller-clock gap. The action's
definition is in ``info.json`` (``features.action.info``) and per episode in
the episodes table (``action_source``). Statistics, quantiles included, are
LeRobot 0.6.1's (:mod:`recorder.export.stats`), so QUANTILES normalisation
finds q01 / q99.

Layout (one data file and one episodes file; no videos)::

    meta/info.json  meta/stats.json  meta/tasks.parquet
    meta/episodes/chunk-000/file-000.parquet
    data/chunk-000/file-000.parquet
    meta/appliance.json          calibration, compensation, policy metadata, events
    meta/calibration/<file>      the calibration files the episodes name, when present

``meta/tasks.parquet`` carries pandas metadata marking ``task`` as the index:
without it LeRobot's loader reads the task strings back as integers.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from recorder.export.common import (
    ACTION_NAMES,
    ACTION_SOURCES,
    STATE_NAMES,
    ExportEpisode,
    Progress,
    action_vector,
    copy_calibration_files,
    load_for_export,
    no_progress,
    prepare_out_dir,
    provenance,
    state_vector,
)
from recorder.export.stats import STAT_KEYS, aggregate_stats, as_json, episode_stats

CODEBASE_VERSION = "v3.0"
ROBOT_TYPE = "kuka_lwr4plus"
CHUNKS_SIZE = 1000
DATA_FILES_SIZE_IN_MB = 100
VIDEO_FILES_SIZE_IN_MB = 500
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"


def features() -> dict:
    scalar = {"shape": [1], "names": None}
    return {
        "observation.state": {
            "dtype": "float32", "shape": [len(STATE_NAMES)], "names": list(STATE_NAMES),
            "info": {"definition": "measured TCP pose in base (m, quaternion x y z w) + filtered compensated F/T wrench "
                                   "in base axes (N, N m about the sensor origin)"},
        },
        "action": {
            "dtype": "float32", "shape": [len(ACTION_NAMES)], "names": list(ACTION_NAMES),
            "info": {"definition": "per episode, see the episodes table's action_source", "action_sources": ACTION_SOURCES},
        },
        "timestamp": {"dtype": "float32", **scalar},
        "frame_index": {"dtype": "int64", **scalar},
        "episode_index": {"dtype": "int64", **scalar},
        "index": {"dtype": "int64", **scalar},
        "task_index": {"dtype": "int64", **scalar},
        "host_time_s": {"dtype": "float64", **scalar, "info": {"definition": "host monotonic time of the frame (s)"}},
        "link_cycle": {"dtype": "int64", **scalar, "info": {"definition": "the link cycle counter held at the frame"}},
        "interpolated": {"dtype": "bool", **scalar, "info": {"definition": "frame inside a controller-clock gap (lost "
                                                                           "measurements), interpolated"}},
    }


def _vector_column(values: np.ndarray) -> pa.FixedSizeListArray:
    values = np.ascontiguousarray(values, dtype=np.float32)
    return pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1), type=pa.float32()), values.shape[1])


def _tasks_table(tasks: list[str]) -> pa.Table:
    table = pa.table({"task_index": pa.array(range(len(tasks)), type=pa.int64()), "task": pa.array(tasks, type=pa.string())})
    pandas_metadata = {
        "index_columns": ["task"],
        "column_indexes": [{"name": None, "field_name": None, "pandas_type": "unicode", "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": None},
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": None},
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.0",
    }
    return table.replace_schema_metadata({b"pandas": json.dumps(pandas_metadata).encode()})


def write_lerobot(items: list[ExportEpisode], out_dir: Path, fps: int, progress: Progress = no_progress) -> Path:
    """Write already-loaded episodes (controller clock at ``fps``) as a LeRobot v3.0 dataset."""
    prepare_out_dir(out_dir)
    tasks = sorted({item.task for item in items})
    task_index = {task: i for i, task in enumerate(tasks)}
    columns: dict[str, list[np.ndarray]] = {name: [] for name in features()}
    episode_rows = []
    all_stats = []
    offset = 0
    for e_index, item in enumerate(items):
        progress(0.5 + 0.4 * e_index / len(items), f"converting {item.path.name}")
        ep = item.episode
        n = len(ep)
        frame = np.arange(n, dtype=np.int64)
        per_frame = {
            "observation.state": state_vector(ep).astype(np.float32),
            "action": action_vector(item, fps).astype(np.float32),
            "timestamp": frame / fps,  # float64 as LeRobot's recorder buffers it (stats); stored float32
            "frame_index": frame,
            "episode_index": np.full(n, e_index, dtype=np.int64),
            "index": offset + frame,
            "task_index": np.full(n, task_index[item.task], dtype=np.int64),
            "host_time_s": ep.t0_host_s + ep.t_s,
            "link_cycle": ep.cycle.astype(np.int64),
            "interpolated": ep.interpolated.astype(bool),
        }
        for name, values in per_frame.items():
            columns[name].append(values)
        stats = episode_stats(per_frame)
        all_stats.append(stats)
        row = {
            "episode_index": e_index,
            "tasks": [item.task],
            "length": n,
            "data/chunk_index": 0,
            "data/file_index": 0,
            "dataset_from_index": offset,
            "dataset_to_index": offset + n,
            "meta/episodes/chunk_index": 0,
            "meta/episodes/file_index": 0,
            "action_source": item.action_source,
        }
        for name, feature in stats.items():
            for stat, value in feature.items():
                row[f"stats/{name}/{stat}"] = np.asarray(value).tolist()
        episode_rows.append(row)
        offset += n

    full = {name: np.concatenate(parts) for name, parts in columns.items()}
    full["timestamp"] = full["timestamp"].astype(np.float32)
    data_table = pa.table(
        {
            name: _vector_column(values) if values.ndim == 2 else pa.array(values)
            for name, values in full.items()
        }
    )
    progress(0.9, "writing parquet files")
    data_file = out_dir / DATA_PATH.format(chunk_index=0, file_index=0)
    data_file.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(data_table, data_file)

    episodes_file = out_dir / EPISODES_PATH
    episodes_file.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pylist(episode_rows, schema=_episodes_schema()), episodes_file)
    pq.write_table(_tasks_table(tasks), out_dir / "meta" / "tasks.parquet")

    info = {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": ROBOT_TYPE,
        "total_episodes": len(items),
        "total_frames": offset,
        "total_tasks": len(tasks),
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": DATA_FILES_SIZE_IN_MB,
        "video_files_size_in_mb": VIDEO_FILES_SIZE_IN_MB,
        "fps": int(fps),
        "splits": {"train": f"0:{len(items)}"},
        "data_path": DATA_PATH,
        "video_path": None,
        "features": features(),
    }
    (out_dir / "meta" / "info.json").write_text(json.dumps(info, indent=2))
    (out_dir / "meta" / "stats.json").write_text(json.dumps(as_json(aggregate_stats(all_stats)), indent=2))
    side = provenance(items, fps)
    side["calibration_files"] = copy_calibration_files(items, out_dir / "meta" / "calibration")
    (out_dir / "meta" / "appliance.json").write_text(json.dumps(side, indent=2, default=str))
    progress(1.0, "done")
    return out_dir


def _episodes_schema() -> pa.Schema:
    fields = [
        ("episode_index", pa.int64()),
        ("tasks", pa.list_(pa.string())),
        ("length", pa.int64()),
        ("data/chunk_index", pa.int64()),
        ("data/file_index", pa.int64()),
        ("dataset_from_index", pa.int64()),
        ("dataset_to_index", pa.int64()),
        ("meta/episodes/chunk_index", pa.int64()),
        ("meta/episodes/file_index", pa.int64()),
        ("action_source", pa.string()),
    ]
    for name in features():
        for stat in STAT_KEYS:
            fields.append((f"stats/{name}/{stat}", pa.list_(pa.int64() if stat == "count" else pa.float64())))
    return pa.schema(fields)


def export_lerobot(paths: list[Path], out_dir: Path, fps: int | None = None, progress: Progress = no_progress) -> Path:
    """Read the episode files and write them as one LeRobot v3.0 dataset in ``out_dir``."""
    items, fps = load_for_export(paths, fps, progress)
    return write_lerobot(items, out_dir, fps, progress)
