"""Recording episodes through the appliance (appliance/service.py Appliance): start and
stop, and the flags of a demonstration that was not an ordinary one (not in teach mode, the
arm left teach mode, the scripted demonstrator failed): kept, listed, left out of imitation
and default exports."""
from __future__ import annotations

from appliance.api import EpisodeInfo
from appliance.errors import UserError
from appliance.store import FLAG_TAG
from drivers.types import LinkMode
from recorder.recorder import RecordingError


class Recording:
    """Part of :class:`appliance.service.Appliance` (its recorder, store, client and event log)."""

    def _mode_left(self, old: LinkMode, new: LinkMode, cause: str) -> None:
        """The link changed the mode by itself: flag a demonstration whose arm left teach mode."""
        watch = self._recording_flags
        if watch is None or old != LinkMode.TEACH:
            return
        flag = f"the arm left teach mode while recording ({cause})"
        if flag not in watch["flags"]:
            watch["flags"].append(flag)
            self.event_log.add("recording", f"episode {watch['episode_id']}: {flag}; the recording goes on but is "
                                            "flagged (left out of imitation and exports): stop it and record again",
                               "warning")

    def start_recording(
        self, name: str = "", task: str = "", board: str = "", kind: str = "demonstration", metadata: dict | None = None
    ) -> int:
        """Start an episode (a kinesthetic demonstration or a rollout); returns its id."""
        self._require_running()
        if self.recorder.recording:
            raise UserError("a recording is already running: stop it first")
        meta = dict(metadata or {})
        meta.setdefault("ft_bias", self.ft_bias.tolist())
        if self.calibration is not None:
            meta.setdefault("calibration_file", str(self.calibration.path))
        try:
            handle = self.recorder.start_episode(kind, task, board, meta, source=self.client.samples())
        except RecordingError as exc:
            raise UserError(str(exc)) from None
        if name:
            self.store.label_episode(handle.id, name)
        if kind == "demonstration":
            self._recording_flags = {"episode_id": handle.id, "flags": []}
            mode = self.client.status().mode
            if mode != LinkMode.TEACH:
                flag = f"recorded while the arm was in {mode.name.lower()} mode, not teach"
                self._recording_flags["flags"].append(flag)
                self.event_log.add("recording", f"episode {handle.id}: {flag}: it is flagged (left out of "
                                                "imitation and exports); switch to Teach to demonstrate", "warning")
            else:
                self.event_log.add("recording", f"recording episode {handle.id}")
        return handle.id

    def add_event(self, kind: str, data: dict | None = None) -> None:
        if self.recorder.recording:
            self.recorder.add_event(kind, data)

    def stop_recording(self) -> EpisodeInfo:
        self._require_running()
        if not self.recorder.recording:
            raise UserError("no recording is running")
        episode_id = self.recorder.episode.id
        watch, self._recording_flags = self._recording_flags, None
        try:
            self.recorder.stop()
        except RecordingError as exc:
            raise UserError(str(exc)) from None
        if watch is not None and watch["flags"]:
            self.flag_episode(episode_id, *watch["flags"])
        info = self.episode_info(episode_id)
        if info.kind == "demonstration":
            flagged = f", FLAGGED: {'; '.join(info.flags)}" if info.flags else ""
            self.event_log.add("recording", f"saved episode {episode_id} ({info.duration_s:.1f} s){flagged}",
                               "warning" if info.flags else "info")
        return info

    def flag_episode(self, episode_id: int, *flags: str) -> None:
        """Mark an episode as not an ordinary recording (kept, listed, left out of imitation and default exports)."""
        row = self._row(episode_id)
        tags = list(row.tags) + [FLAG_TAG + f for f in flags if f and FLAG_TAG + f not in row.tags]
        self.store.label_episode(episode_id, row.name, tags=tags)

    def end_failed_demonstration(self, episode_id: int, why: str) -> None:
        """Stop the recording of a demonstration that failed: kept, flagged with ``why``, said in the event log."""
        if self._recording_flags is not None:
            self._recording_flags["flags"].append(why)
        info = self.stop_recording()
        self.event_log.add("recording", f"scripted demonstration: {why}; episode {info.episode_id} is kept and "
                                        "flagged", "error")
        if self.client.status().mode != LinkMode.STOPPED:
            self.set_mode("hold")
