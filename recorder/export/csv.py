"""Export to plain CSV: one ``episode-NNNN.csv`` per episode plus ``episode-NNNN.json`` metadata.

Columns: ``t_s``, ``cycle``, ``mode``, then measured pose, compensated F/T
wrench in base, pose setpoint, force setpoint, KRC wrench estimate and joint
positions, each named with its unit.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from recorder.export.common import ExportEpisode, Progress, copy_calibration_files, load_for_export, no_progress, prepare_out_dir, provenance

_AXES = ("x", "y", "z")
_QUAT = ("qx", "qy", "qz", "qw")
_WRENCH = ("fx_n", "fy_n", "fz_n", "tx_nm", "ty_nm", "tz_nm")


def columns(ep) -> list[tuple[str, np.ndarray]]:
    """(header, values (N,)) of every CSV column, in order."""
    groups = [
        ("pos", [f"{a}_m" for a in _AXES], ep.position_m),
        ("quat", list(_QUAT), ep.quaternion_xyzw),
        ("ft_base", list(_WRENCH), ep.wrench_ft_base),
        ("setpoint_pos", [f"{a}_m" for a in _AXES], ep.setpoint_position_m),
        ("setpoint_quat", list(_QUAT), ep.setpoint_quaternion_xyzw),
        ("setpoint_wrench", list(_WRENCH), ep.setpoint_wrench),
        ("krc_wrench", list(_WRENCH), ep.wrench_krc),
        ("joint_pos", [f"{j}_rad" for j in ("a1", "a2", "e1", "a3", "a4", "a5", "a6")], ep.joint_position_rad),
    ]
    out = [("t_s", ep.t_s), ("cycle", ep.cycle), ("mode", ep.mode)]
    for prefix, names, values in groups:
        out.extend((f"{prefix}_{name}", values[:, j]) for j, name in enumerate(names))
    return out


def write_csv(items: list[ExportEpisode], out_dir: Path, fps: int, progress: Progress = no_progress) -> Path:
    prepare_out_dir(out_dir)
    side = provenance(items, fps)
    side["calibration_files"] = copy_calibration_files(items, out_dir / "calibration")
    for i, item in enumerate(items):
        progress(i, len(items), f"writing episode-{i:04d}.csv")
        cols = columns(item.episode)
        with open(out_dir / f"episode-{i:04d}.csv", "w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow([name for name, _ in cols])
            writer.writerows(zip(*[values.tolist() for _, values in cols]))
        (out_dir / f"episode-{i:04d}.json").write_text(
            json.dumps({**side["episodes"][i], "fps": fps, "calibration_files": side["calibration_files"]}, indent=2, default=str)
        )
    progress(len(items), len(items), "done")
    return out_dir


def export_csv(paths: list[Path], out_dir: Path, fps: int | None = None, progress: Progress = no_progress) -> Path:
    items, fps = load_for_export(paths, fps, progress)
    return write_csv(items, out_dir, fps, progress)
