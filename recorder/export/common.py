"""What every export format shares: the episode list on the controller clock, feature vectors, metadata.

Frames are on the robot controller's clock (``Episode.krc_t_s``): one frame
per controller cycle by default, or frames ``k / fps`` resampled from it. A
frame inside a gap of the controller clock (lost measurements) is
interpolated and flagged ``interpolated``; the host's receive time of each
frame is kept as ``host_time_s``.

``observation.state`` = measured TCP pose (position m, quaternion x y z w) +
the filtered, compensated F/T wrench in base axes (N, N m, torque about the
sensor origin). ``action`` (13 wide, the same names) depends on how the
episode was made, stated per episode as its ``action_source``:

- ``measured_next`` (demonstrations, recorded in teach mode: the
  demonstrator moves the arm, the robot commands nothing): the next frame's
  measured pose and filtered contact wrench, i.e. where the demonstrator
  took the tool and how hard it pressed;
- ``commanded`` (rollouts and calibrations, executed by the robot): the
  pose setpoint in effect at the next frame and the commanded contact
  wrench in base axes (the negated ``addTcpFT`` force/torque setpoint,
  rotated from the task frame; torque about the TCP).

The last frame's action is the last frame's own value.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from recorder.reader import Episode, load_episode

STATE_NAMES = ("x", "y", "z", "qx", "qy", "qz", "qw", "fx", "fy", "fz", "tx", "ty", "tz")
ACTION_NAMES = STATE_NAMES
ACTION_SOURCES = {
    "measured_next": "the next frame's measured TCP pose and filtered contact wrench (base axes): the demonstrator's motion",
    "commanded": "the TCP pose setpoint in effect at the next frame and the commanded contact wrench "
                 "(-addTcpFT rotated into base axes, torque about the TCP)",
}


class ExportError(RuntimeError):
    """An export that cannot be done (no episodes, unreadable file, existing output)."""


class Progress(Protocol):
    """Progress of a long export: ``fraction`` 0..1 done, ``message`` what is being done now
    (the shape of ``appliance.api.Progress``)."""

    def __call__(self, fraction: float, message: str) -> None: ...


def no_progress(fraction: float, message: str) -> None:
    return None


@dataclass(frozen=True)
class ExportEpisode:
    """One episode to export: its file, task, kind, the frames on the controller clock and the recorded cycles."""

    path: Path
    task: str
    kind: str
    episode: Episode  # frames on the controller clock at the export's fps
    recorded: Episode  # the recorded cycles (for actions at other instants)

    @property
    def action_source(self) -> str:
        return action_source(self.kind)


def action_source(kind: str) -> str:
    """``measured_next`` for demonstrations (teach mode), ``commanded`` for what the robot executed."""
    return "measured_next" if kind == "demonstration" else "commanded"


def state_vector(ep: Episode) -> np.ndarray:
    return np.concatenate((ep.position_m, ep.quaternion_xyzw, ep.wrench_ft_filtered_base), axis=1)


def action_vector(item: ExportEpisode, fps: int) -> np.ndarray:
    """The per-frame action of an episode (see the module docstring)."""
    ep = item.episode
    if item.action_source == "measured_next":
        state = state_vector(ep)
        return np.concatenate((state[1:], state[-1:]), axis=0)
    # The setpoint a cycle sends is what the controller tracks during the next cycle: the one in
    # effect at the next frame was sent one cycle before it.
    at = item.recorded.at_controller_times(ep.krc_t_s + 1.0 / fps - item.recorded.cycle_s)
    R_base_tcp = Rotation.from_quat(at.setpoint_quaternion_xyzw).as_matrix()
    contact = -at.setpoint_wrench
    wrench = np.concatenate(
        (np.einsum("nij,nj->ni", R_base_tcp, contact[:, :3]), np.einsum("nij,nj->ni", R_base_tcp, contact[:, 3:])), axis=1
    )
    return np.concatenate((at.setpoint_position_m, at.setpoint_quaternion_xyzw, wrench), axis=1)


def cycle_rate_hz(ep: Episode) -> int:
    return int(round(1.0 / ep.cycle_s))


def load_for_export(paths: list[Path], fps: int | None, progress: Progress = no_progress) -> tuple[list[ExportEpisode], int]:
    """Load the episodes on their controller clock: ``fps`` or, by default, the first episode's cycle rate."""
    if not paths:
        raise ExportError("no episodes to export")
    if fps is not None and fps <= 0:
        raise ExportError(f"--fps must be a positive number of frames per second, got {fps}")
    loaded: list[ExportEpisode] = []
    for i, path in enumerate(paths):
        progress(0.5 * i / len(paths), f"reading {path.name}")
        recorded = load_episode(path)
        if len(recorded) < 2:
            raise ExportError(f"{path} holds {len(recorded)} cycle(s): an episode needs at least two")
        if fps is None:
            fps = cycle_rate_hz(recorded)
        frames = recorded.on_controller_clock(None if fps == cycle_rate_hz(recorded) else float(fps))
        episode_md = recorded.metadata.get("episode", {})
        task = episode_md.get("task", "") or "unnamed task"
        loaded.append(ExportEpisode(path, task, episode_md.get("kind", "demonstration"), frames, recorded))
    return loaded, int(fps)


def provenance(items: list[ExportEpisode], fps: int) -> dict:
    """Calibration, compensation, clock and policy metadata of every exported episode, for the side files."""
    out = []
    for index, item in enumerate(items):
        md = item.episode.metadata
        episode_md = md.get("episode", {})
        out.append(
            {
                "episode_index": index,
                "source_file": str(item.path),
                "task": item.task,
                "kind": item.kind,
                "action_source": item.action_source,
                "frames": len(item.episode),
                "controller_cycles": item.recorded.controller_cycles,
                "recorded_cycles": len(item.recorded),
                "interpolated_frames": int(np.count_nonzero(item.episode.interpolated)),
                "episode": episode_md,
                "recording": md.get("recording", {}),
                "episode_end": md.get("episode_end", {}),
                "recovery": md.get("recovery"),
                "calibration_file": episode_md.get("calibration_file", ""),
                "calibration_id": episode_md.get("calibration_id", ""),
                "policy_parameters": _maybe_json(episode_md.get("policy_parameters", "null")),
                "events": item.episode.events,
            }
        )
    return {
        "fps": fps,
        "clock": "controller (robot) clock: frame k at k / fps s after the episode's first cycle; host_time_s kept per frame",
        "observation.state": {"names": list(STATE_NAMES), "source": "measured TCP pose in base + filtered compensated F/T wrench in base axes"},
        "action": {"names": list(ACTION_NAMES), "sources": ACTION_SOURCES},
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
