"""Export to plain CSV: one ``episode-NNNN.csv`` per episode plus ``episode-NNNN.json`` metadata.

Columns: ``t_s`` (controller clock, frame k at k / fps), ``host_time_s``,
``cycle``, ``mode``, ``interpolated`` (1: a frame inside a controller-clock
gap), ``ft_valid``, then measured pose, filtered and unfiltered compensated
F/T wrench in base, pose setpoint, force setpoint, KRC wrench estimate,
joint positions and the action (``action_source`` in the side file), each
named with its unit.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from recorder.export.common import (
    ExportEpisode,
    Progress,
    action_vector,
    copy_calibration_files,
    load_for_export,
    no_progress,
    prepare_out_dir,
    provenance,
)

_AXES = ("x", "y", "z")
_QUAT = ("qx", "qy", "qz", "qw")
_WRENCH = ("fx_n", "fy_n", "fz_n", "tx_nm", "ty_nm", "tz_nm")


def columns(item: ExportEpisode, fps: int) -> list[tuple[str, np.ndarray]]:
    """(header, values (N,)) of every CSV column, in order."""
    ep = item.episode
    action_units = [f"{a}_m" for a in _AXES] + list(_QUAT) + list(_WRENCH)
    groups = [
        ("pos", [f"{a}_m" for a in _AXES], ep.position_m),
        ("quat", list(_QUAT), ep.quaternion_xyzw),
        ("ft_base", list(_WRENCH), ep.wrench_ft_filtered_base),
        ("ft_base_unfiltered", list(_WRENCH), ep.wrench_ft_base),
        ("setpoint_pos", [f"{a}_m" for a in _AXES], ep.setpoint_position_m),
        ("setpoint_quat", list(_QUAT), ep.setpoint_quaternion_xyzw),
        ("setpoint_wrench", list(_WRENCH), ep.setpoint_wrench),
        ("krc_wrench", list(_WRENCH), ep.wrench_krc),
        ("joint_pos", [f"{j}_rad" for j in ("a1", "a2", "e1", "a3", "a4", "a5", "a6")], ep.joint_position_rad),
        ("action", action_units, action_vector(item, fps)),
    ]
    out = [
        ("t_s", ep.krc_t_s), ("host_time_s", ep.t0_host_s + ep.t_s), ("cycle", ep.cycle), ("mode", ep.mode),
        ("interpolated", ep.interpolated.astype(np.int64)), ("ft_valid", ep.ft_valid.astype(np.int64)),
    ]
    for prefix, names, values in groups:
        out.extend((f"{prefix}_{name}", values[:, j]) for j, name in enumerate(names))
    return out


def write_csv(items: list[ExportEpisode], out_dir: Path, fps: int, progress: Progress = no_progress) -> Path:
    prepare_out_dir(out_dir)
    side = provenance(items, fps)
    side["calibration_files"] = copy_calibration_files(items, out_dir / "calibration")
    for i, item in enumerate(items):
        progress(0.5 + 0.5 * i / len(items), f"writing episode-{i:04d}.csv")
        cols = columns(item, fps)
        with open(out_dir / f"episode-{i:04d}.csv", "w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow([name for name, _ in cols])
            writer.writerows(zip(*[values.tolist() for _, values in cols]))
        (out_dir / f"episode-{i:04d}.json").write_text(
            json.dumps({**side["episodes"][i], "fps": fps, "calibration_files": side["calibration_files"]}, indent=2, default=str)
        )
    progress(1.0, "done")
    return out_dir


def export_csv(paths: list[Path], out_dir: Path, fps: int | None = None, progress: Progress = no_progress) -> Path:
    items, fps = load_for_export(paths, fps, progress)
    return write_csv(items, out_dir, fps, progress)
