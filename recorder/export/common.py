"""What every export format shares: the episode list, feature vectors and metadata.

``observation.state`` = measured TCP pose (position m, quaternion x y z w) +
compensated F/T wrench in base axes (N, N m); ``action`` = the pose setpoint
each cycle commanded + its force/torque setpoint (task frame). Both 13 wide.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from recorder.reader import Episode, load_episode

STATE_NAMES = ("x", "y", "z", "qx", "qy", "qz", "qw", "fx", "fy", "fz", "tx", "ty", "tz")
ACTION_NAMES = ("x", "y", "z", "qx", "qy", "qz", "qw", "fx", "fy", "fz", "tx", "ty", "tz")


class ExportError(RuntimeError):
    """An export that cannot be done (no episodes, unreadable file, existing output)."""


class Progress(Protocol):
    def __call__(self, done: int, total: int, message: str) -> None: ...


def no_progress(done: int, total: int, message: str) -> None:
    return None


@dataclass(frozen=True)
class ExportEpisode:
    """One episode to export: its file, task string and the loaded arrays."""

    path: Path
    task: str
    episode: Episode


def state_vector(ep: Episode) -> np.ndarray:
    return np.concatenate((ep.position_m, ep.quaternion_xyzw, ep.wrench_ft_base), axis=1)


def action_vector(ep: Episode) -> np.ndarray:
    return np.concatenate((ep.setpoint_position_m, ep.setpoint_quaternion_xyzw, ep.setpoint_wrench), axis=1)


def native_rate_hz(ep: Episode) -> float:
    if len(ep) < 2:
        raise ExportError("an episode needs at least two cycles to have a rate")
    return float(1.0 / np.median(np.diff(ep.t_s)))


def load_for_export(paths: list[Path], fps: int | None, progress: Progress = no_progress) -> tuple[list[ExportEpisode], int]:
    """Load the episodes on one uniform clock: ``fps`` or, by default, the first episode's cycle rate."""
    if not paths:
        raise ExportError("no episodes to export")
    loaded: list[ExportEpisode] = []
    for i, path in enumerate(paths):
        progress(i, len(paths), f"reading {path.name}")
        native = load_episode(path)
        if fps is None:
            fps = int(round(native_rate_hz(native)))
        task = native.metadata.get("episode", {}).get("task", "") or "unnamed task"
        loaded.append(ExportEpisode(path, task, native.resample(float(fps))))
    return loaded, int(fps)


def provenance(items: list[ExportEpisode], fps: int) -> dict:
    """Calibration, compensation and policy metadata of every exported episode, for the side files."""
    out = []
    for index, item in enumerate(items):
        md = item.episode.metadata
        episode_md = md.get("episode", {})
        out.append(
            {
                "episode_index": index,
                "source_file": str(item.path),
                "task": item.task,
                "frames": len(item.episode),
                "episode": episode_md,
                "recording": md.get("recording", {}),
                "episode_end": md.get("episode_end", {}),
                "recovery": md.get("recovery"),
                "calibration_file": episode_md.get("calibration_file", ""),
                "policy_parameters": _maybe_json(episode_md.get("policy_parameters", "null")),
                "events": item.episode.events,
            }
        )
    return {
        "fps": fps,
        "observation.state": {"names": list(STATE_NAMES), "source": "measured TCP pose in base + compensated F/T wrench in base axes"},
        "action": {"names": list(ACTION_NAMES), "source": "TCP pose setpoint + force/torque setpoint (task frame)"},
        "episodes": out,
    }


def _maybe_json(text: str):
    try:
        return json.loads(text)
    except (TypeError, json.JSONDecodeError):
        return text


def prepare_out_dir(out_dir: Path) -> None:
    if out_dir.exists() and any(out_dir.iterdir()):
        raise ExportError(f"output directory {out_dir} is not empty; choose a new one")
    out_dir.mkdir(parents=True, exist_ok=True)


def copy_calibration_files(items: list[ExportEpisode], target_dir: Path) -> list[str]:
    """Copy each distinct existing calibration file into ``target_dir``; returns the names copied."""
    copied = []
    for item in items:
        name = item.episode.metadata.get("episode", {}).get("calibration_file", "")
        source = Path(name) if name else None
        if source is None or not source.is_file() or source.name in copied:
            continue
        target_dir.mkdir(parents=True, exist_ok=True)
        (target_dir / source.name).write_bytes(source.read_bytes())
        copied.append(source.name)
    return copied

