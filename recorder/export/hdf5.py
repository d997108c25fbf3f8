"""Export to a robomimic-style HDF5 file (``data.hdf5``).

``data`` holds one group per episode, ``demo_0``, ``demo_1``, ... with
``actions`` (N, 13; attribute ``action_source``, see
:mod:`recorder.export.common`), ``obs/*`` (eef_pos, eef_quat,
ft_wrench_base (filtered), ft_wrench_base_unfiltered, ft_wrench_sensor,
krc_wrench, joint_pos, joint_torque), ``rewards`` and ``dones`` (N,),
``timestamps`` (N,, controller clock), ``host_time_s`` (N,),
``interpolated`` (N,, frames inside a controller-clock gap) and attribute
``num_samples``; ``data`` carries ``total`` and ``env_args`` (JSON), and
``meta`` the calibration, compensation and policy metadata as JSON.
"""
from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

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
)

FILE_NAME = "data.hdf5"


def write_hdf5(items: list[ExportEpisode], out_dir: Path, fps: int, progress: Progress = no_progress) -> Path:
    prepare_out_dir(out_dir)
    path = out_dir / FILE_NAME
    side = provenance(items, fps)
    side["calibration_files"] = copy_calibration_files(items, out_dir / "calibration")
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        total = 0
        for i, item in enumerate(items):
            progress(0.5 + 0.5 * i / len(items), f"writing demo_{i}")
            ep = item.episode
            n = len(ep)
            demo = data.create_group(f"demo_{i}")
            demo.attrs["num_samples"] = n
            demo.attrs["task"] = item.task
            demo.attrs["source_file"] = str(item.path)
            demo.attrs["action_source"] = item.action_source
            demo.create_dataset("actions", data=action_vector(item, fps))
            demo.create_dataset("timestamps", data=np.arange(n) / fps)
            demo.create_dataset("host_time_s", data=ep.t0_host_s + ep.t_s)
            demo.create_dataset("interpolated", data=ep.interpolated.astype(bool))
            demo.create_dataset("rewards", data=np.zeros(n))
            dones = np.zeros(n, dtype=np.int64)
            dones[-1:] = 1
            demo.create_dataset("dones", data=dones)
            obs = demo.create_group("obs")
            for name, values in (
                ("eef_pos", ep.position_m),
                ("eef_quat", ep.quaternion_xyzw),
                ("ft_wrench_base", ep.wrench_ft_filtered_base),
                ("ft_wrench_base_unfiltered", ep.wrench_ft_base),
                ("ft_wrench_sensor", ep.wrench_ft_sensor),
                ("krc_wrench", ep.wrench_krc),
                ("joint_pos", ep.joint_position_rad),
                ("joint_torque", ep.joint_torque_nm),
            ):
                obs.create_dataset(name, data=values)
            total += n
        data.attrs["total"] = total
        data.attrs["env_args"] = json.dumps(
            {"env_name": "skill-appliance", "type": "real_robot", "env_kwargs": {"fps": fps, "action_names": list(ACTION_NAMES), "state_names": list(STATE_NAMES)}}
        )
        f.create_dataset("meta", data=json.dumps(side, default=str))
    progress(1.0, "done")
    return path


def export_hdf5(paths: list[Path], out_dir: Path, fps: int | None = None, progress: Progress = no_progress) -> Path:
    items, fps = load_for_export(paths, fps, progress)
    return write_hdf5(items, out_dir, fps, progress)
