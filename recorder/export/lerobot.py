"""Export to a LeRobot dataset, codebase version v3.0, written with pyarrow alone.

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

CODEBASE_VERSION = "v3.0"
ROBOT_TYPE = "kuka_lwr4plus"
CHUNKS_SIZE = 1000
DATA_FILES_SIZE_IN_MB = 100
VIDEO_FILES_SIZE_IN_MB = 500
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"
STATS = ("min", "max", "mean", "std", "count")


def features() -> dict:
    scalar = {"shape": [1], "names": None}
    return {
        "observation.state": {"dtype": "float32", "shape": [len(STATE_NAMES)], "names": list(STATE_NAMES)},
        "action": {"dtype": "float32", "shape": [len(ACTION_NAMES)], "names": list(ACTION_NAMES)},
        "timestamp": {"dtype": "float32", **scalar},
        "frame_index": {"dtype": "int64", **scalar},
        "episode_index": {"dtype": "int64", **scalar},
        "index": {"dtype": "int64", **scalar},
        "task_index": {"dtype": "int64", **scalar},
    }


def _vector_column(values: np.ndarray) -> pa.FixedSizeListArray:
    values = np.ascontiguousarray(values, dtype=np.float32)
    return pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1), type=pa.float32()), values.shape[1])


def _stats(values: np.ndarray) -> dict:
    v = np.asarray(values, dtype=np.float64).reshape(len(values), -1)
    return {
        "min": v.min(axis=0).tolist(),
        "max": v.max(axis=0).tolist(),
        "mean": v.mean(axis=0).tolist(),
        "std": v.std(axis=0).tolist(),
        "count": [int(len(v))],
    }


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
    """Write already-loaded episodes (uniform clock at ``fps``) as a LeRobot v3.0 dataset."""
    prepare_out_dir(out_dir)
    tasks = sorted({item.task for item in items})
    task_index = {task: i for i, task in enumerate(tasks)}
    columns: dict[str, list[np.ndarray]] = {name: [] for name in features()}
    episode_rows = []
    offset = 0
    for e_index, item in enumerate(items):
        progress(e_index, len(items), f"converting {item.path.name}")
        n = len(item.episode)
        frame = np.arange(n, dtype=np.int64)
        per_frame = {
            "observation.state": state_vector(item.episode).astype(np.float32),
            "action": action_vector(item.episode).astype(np.float32),
            "timestamp": (frame / fps).astype(np.float32),
            "frame_index": frame,
            "episode_index": np.full(n, e_index, dtype=np.int64),
            "index": offset + frame,
            "task_index": np.full(n, task_index[item.task], dtype=np.int64),
        }
        for name, values in per_frame.items():
            columns[name].append(values)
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
        }
        for name, values in per_frame.items():
            for stat, value in _stats(values).items():
                row[f"stats/{name}/{stat}"] = value
        episode_rows.append(row)
        offset += n

    full = {name: np.concatenate(parts) for name, parts in columns.items()}
    data_table = pa.table(
        {
            name: _vector_column(values) if values.ndim == 2 else pa.array(values)
            for name, values in full.items()
        }
    )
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
    (out_dir / "meta" / "stats.json").write_text(json.dumps({name: _stats(values) for name, values in full.items()}, indent=2))
    side = provenance(items, fps)
    side["calibration_files"] = copy_calibration_files(items, out_dir / "meta" / "calibration")
    (out_dir / "meta" / "appliance.json").write_text(json.dumps(side, indent=2, default=str))
    progress(len(items), len(items), "done")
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
    ]
    for name in features():
        for stat in STATS:
            fields.append((f"stats/{name}/{stat}", pa.list_(pa.int64() if stat == "count" else pa.float64())))
    return pa.schema(fields)


def export_lerobot(paths: list[Path], out_dir: Path, fps: int | None = None, progress: Progress = no_progress) -> Path:
    """Read the episode files and write them as one LeRobot v3.0 dataset in ``out_dir``."""
    items, fps = load_for_export(paths, fps, progress)
    return write_lerobot(items, out_dir, fps, progress)
