"""The recorded episodes as the panel lists them (appliance/service.py Appliance): their
summaries (duration, peak contact force; read once per file version), arrays, deletion and
export."""
from __future__ import annotations

import functools
import os

import numpy as np

from appliance.api import EpisodeInfo, Progress
from appliance.errors import UserError
from appliance.store import StoreError
from recorder.reader import EpisodeReadError, load_episode


def _episode_summary(path: str) -> tuple[float, float]:
    """Duration (s, on the robot's clock: in lockstep the host's runs otherwise) and peak
    compensated contact force (N) of a recorded episode (read once per file version: listing
    episodes must not reread every file)."""
    try:
        stat = os.stat(path)
    except OSError:
        return 0.0, 0.0
    return _episode_summary_of(path, stat.st_size, stat.st_mtime_ns)


@functools.lru_cache(maxsize=4096)
def _episode_summary_of(path: str, _size: int, _mtime_ns: int) -> tuple[float, float]:
    try:
        ep = load_episode(path)
    except (EpisodeReadError, OSError):
        return 0.0, 0.0
    if len(ep.t_s) == 0:
        return 0.0, 0.0
    wrench = ep.wrench_ft_base[ep.ft_valid.astype(bool)] if ep.ft_valid.any() else ep.wrench_krc
    peak = float(np.linalg.norm(wrench[:, :3], axis=1).max()) if len(wrench) else 0.0
    return float(ep.krc_t_s[-1] - ep.krc_t_s[0]), peak


class EpisodeLibrary:
    """Part of :class:`appliance.service.Appliance` (its store and event log)."""

    def _row(self, episode_id: int):
        self._require_running()
        try:
            return self.store.get_episode(episode_id)
        except StoreError:
            raise UserError(f"there is no episode {episode_id}") from None

    def episode_info(self, episode_id: int) -> EpisodeInfo:
        row = self._row(episode_id)
        duration, peak = _episode_summary(row.path)
        return EpisodeInfo(
            episode_id=row.id, kind=row.kind, name=row.name, task=row.task, board=row.board,
            started_at=row.started_at, duration_s=duration, peak_force_n=peak, path=row.path, flags=row.flags,
        )

    def episodes(self, kind: str | None = None) -> list[EpisodeInfo]:
        """The finished episodes (one being recorded is listed once it is saved)."""
        self._require_running()
        return [self.episode_info(row.id) for row in self.store.list_episodes(kind=kind) if row.status != "recording"]

    def episode_arrays(self, episode_id: int):
        """The episode as aligned arrays (recorder.reader.Episode)."""
        row = self._row(episode_id)
        try:
            return load_episode(row.path)
        except EpisodeReadError as exc:
            raise UserError(f"episode {episode_id} cannot be read: {exc}") from None

    def delete_episode(self, episode_id: int, who: str = "") -> None:
        row = self._row(episode_id)
        self.store.delete_episode(episode_id)
        self.event_log.add("store", f"deleted episode {episode_id} ({row.name or row.kind}); its file is kept",
                           who=who)

    # --- export -----------------------------------------------------------------
    def export(self, fmt: str, out_dir: str, episode_ids: list[int] | None, progress: Progress | None = None) -> str:
        """Export episodes (default: every unflagged one; flagged ones only when chosen) to ``out_dir``."""
        from recorder.export import ExportError, export_episodes, no_progress

        self._require_running()
        if episode_ids:
            rows = [self._row(i) for i in episode_ids]
        else:
            every = self.store.list_episodes()
            rows = [r for r in every if not r.flags]
            if not rows:
                left = len(every) - len(rows)
                raise UserError("no episodes to export" + (f" ({left} flagged ones are left out unless chosen)"
                                                           if left else ""))
        try:
            export_episodes([r.path for r in rows], out_dir, fmt, progress=progress or no_progress)
        except (ValueError, OSError, ExportError, EpisodeReadError) as exc:
            self.event_log.add("export", f"export failed: {exc}", "error")
            raise UserError(f"export failed: {exc}") from None
        self.event_log.add("export", f"exported {len(rows)} episode(s) as {fmt} to {out_dir}")
        return str(out_dir)
