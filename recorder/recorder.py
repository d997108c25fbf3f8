"""The recorder: a thread that drains the link's ring into one MCAP file per episode.

The link never waits for it: the ring is single-writer and the recorder only
reads (copies) what is there; if it falls a whole ring behind it loses
records and says so (``ring_lost`` in the file and the status). Each pass
reads everything new, converts it as one batch and, at least every
``sync_period_s``, closes the chunk and fsyncs, so a kill -9 loses at most
``sync_period_s + poll_period_s`` plus one batch's conversion time of data.

Typical use (the appliance owns the ring and the store)::

    recorder = Recorder(data_dir, store, ring=link_ring)
    episode = recorder.start_episode("demonstration", task="planing", board="oak-1")
    recorder.add_event("operator_entry", {"chip_weight_g": 1.8})
    path = recorder.stop()
"""
from __future__ import annotations

import datetime as _dt
import queue
import threading
import time
from dataclasses import dataclass
from importlib import metadata as _importlib_metadata
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from calibration.gravity_compensation import GravityCompensator
from recorder.mcap_writer import EpisodeWriter, RecordingError

RECORDINGS_DIR = "recordings"
EPISODE_KINDS = ("demonstration", "rollout", "calibration")
STORED_KINDS = ("demonstration", "rollout")  # the session store's episodes; a calibration's file names its recording


class CycleSource(Protocol):
    """What the recorder drains: :class:`drivers.ring.RingReader` has this shape."""

    lost: int

    def read(self, max_records: int | None = None) -> np.ndarray: ...


class RingLike(Protocol):
    def reader(self, from_start: bool = False) -> CycleSource: ...


def software_version() -> str:
    try:
        return _importlib_metadata.version("skill-appliance")
    except _importlib_metadata.PackageNotFoundError:
        return "unknown"


@dataclass(frozen=True)
class EpisodeHandle:
    """The episode being recorded: store id (None without a store) and file path."""

    id: int | None
    path: Path
    kind: str


@dataclass
class RecorderStatus:
    recording: bool
    path: Path | None = None
    cycles: int = 0
    messages: int = 0
    missing_cycles: int = 0
    ring_lost: int = 0
    last_sync_monotonic_s: float = 0.0
    thread_cpu_s: float = 0.0
    error: str | None = None


class Recorder:
    """Records episodes from a ring of CYCLE_SAMPLE_DTYPE records into ``data_dir/recordings``.

    ``store``: an :class:`appliance.store.SessionStore` (optional) that gets an
    episode row per demonstration or rollout. ``ring``: the link's ring; each
    episode reads from the moment it starts (or pass ``source=`` to
    :meth:`start_episode`). ``compensator``: calibration's tool-load
    compensation for the F/T channels (reassign it after a new tare or
    calibration); ``cycle_s``: the controller's cycle (the F/T filter's step).
    """

    def __init__(
        self,
        data_dir: str | Path,
        store: Any = None,
        *,
        ring: RingLike | None = None,
        compensator: GravityCompensator | None = None,
        cycle_s: float = 0.001,
        sync_period_s: float = 0.1,
        poll_period_s: float = 0.02,
        max_batch: int = 2000,
        operator: str = "",
        session_id: int | None = None,
    ):
        if sync_period_s <= 0 or poll_period_s <= 0:
            raise RecordingError("sync_period_s and poll_period_s must be positive")
        self.data_dir = Path(data_dir)
        self.recordings_dir = self.data_dir / RECORDINGS_DIR
        self.store = store
        self.ring = ring
        self.compensator = compensator
        self.cycle_s = cycle_s
        self.sync_period_s = sync_period_s
        self.poll_period_s = poll_period_s
        self.max_batch = max_batch
        self.operator = operator
        self.session_id = session_id
        self._events: queue.SimpleQueue = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._writer: EpisodeWriter | None = None
        self._episode: EpisodeHandle | None = None
        self._error: BaseException | None = None
        self._thread_cpu_s = 0.0
        self._last_sync_s = 0.0

    @property
    def recording(self) -> bool:
        return self._thread is not None

    @property
    def episode(self) -> EpisodeHandle | None:
        return self._episode

    def start_episode(
        self,
        kind: str,
        task: str = "",
        board: str = "",
        metadata: dict | None = None,
        *,
        source: CycleSource | None = None,
    ) -> EpisodeHandle:
        """Open a new episode file and start draining; returns its id and path.

        ``metadata`` may carry ``operator``, ``calibration_file``,
        ``policy_parameters`` (any JSON value) and anything else; it lands in
        the file's ``episode`` metadata record (with ``calibration_id``, the
        calibration file's stem) and the store. Calibration recordings get no
        store row (id None).
        """
        if self.recording:
            raise RecordingError(f"already recording {self._episode.path}; stop() it first")
        if kind not in EPISODE_KINDS:
            raise RecordingError(f"episode kind must be one of {EPISODE_KINDS}, got {kind!r}")
        if source is None:
            if self.ring is None:
                raise RecordingError("no cycle source: give the Recorder a ring or start_episode a source")
            source = self.ring.reader()
        self.recordings_dir.mkdir(parents=True, exist_ok=True)
        extra = dict(metadata or {})
        started = _dt.datetime.now(_dt.timezone.utc)
        episode_id = None
        stamp = started.strftime("%Y%m%dT%H%M%S_%fZ")
        path = self.recordings_dir / f"{kind}_{stamp}.mcap"
        if self.store is not None and kind in STORED_KINDS:
            episode_id = self.store.create_episode(kind, str(path), task, board, extra, session_id=self.session_id)
            path = self.recordings_dir / f"episode-{episode_id:06d}_{kind}_{stamp}.mcap"
            self.store.set_episode_path(episode_id, str(path))
        calibration_file = extra.pop("calibration_file", "")
        file_metadata = {
            "episode_id": "" if episode_id is None else str(episode_id),
            "kind": kind,
            "task": task,
            "board": board,
            "operator": str(extra.pop("operator", self.operator)),
            "started_at_utc": started.isoformat(),
            "software_version": software_version(),
            "calibration_file": str(calibration_file),
            "calibration_id": Path(calibration_file).stem if calibration_file else "",
            "policy_parameters": extra.pop("policy_parameters", None),
            "session_id": "" if self.session_id is None else str(self.session_id),
            **extra,
        }
        try:
            self._writer = EpisodeWriter(
                path, file_metadata, clock_offset_s=time.time() - time.monotonic(), compensator=self.compensator,
                cycle_s=self.cycle_s,
            )
        except (OSError, RecordingError):
            if episode_id is not None:
                self.store.finish_episode(episode_id, "failed")
            raise
        self._episode = EpisodeHandle(episode_id, path, kind)
        self._error = None
        self._stop.clear()
        self._last_sync_s = time.monotonic()
        self._thread = threading.Thread(target=self._run, args=(source,), name="recorder", daemon=True)
        self._thread.start()
        return self._episode

    def add_event(self, kind: str, data: dict | None = None, t_host_s: float | None = None) -> None:
        """Queue an event (operator entry, annotation...) for the file; thread-safe, never blocks."""
        if not self.recording:
            raise RecordingError(f"no episode is being recorded: event {kind!r} has nowhere to go")
        self._events.put((kind, time.monotonic() if t_host_s is None else t_host_s, dict(data or {})))

    def status(self) -> RecorderStatus:
        w = self._writer
        if w is None:
            return RecorderStatus(recording=False, thread_cpu_s=self._thread_cpu_s)
        return RecorderStatus(
            recording=self.recording,
            path=w.path,
            cycles=w.cycles_written,
            messages=w.messages_written,
            missing_cycles=w.missing_cycles,
            ring_lost=w.ring_lost,
            last_sync_monotonic_s=self._last_sync_s,
            thread_cpu_s=self._thread_cpu_s,
            error=None if self._error is None else repr(self._error),
        )

    def stop(self, end_metadata: dict | None = None) -> Path:
        """Drain what is left, finish the file (footer, index) and return its path."""
        if not self.recording:
            raise RecordingError("stop(): no episode is being recorded")
        self._stop.set()
        self._thread.join()
        self._thread = None
        writer, episode = self._writer, self._episode
        status = "complete"
        try:
            if self._error is None:
                writer.close(end_metadata)
        except (OSError, RecordingError) as error:
            self._error = error
        if self._error is not None:
            status = "failed"
        if self.store is not None and episode.id is not None:
            self.store.finish_episode(episode.id, status, writer.cycles_written)
        if self._error is not None:
            raise RecordingError(f"recording {episode.path} failed: {self._error!r}") from self._error
        return episode.path

    def _run(self, source: CycleSource) -> None:
        writer = self._writer
        cpu0 = time.thread_time()
        lost_seen = source.lost
        try:
            while True:
                stopping = self._stop.is_set()
                while True:
                    records = source.read(self.max_batch)
                    lost = source.lost - lost_seen
                    lost_seen = source.lost
                    if len(records) or lost:
                        writer.write_cycles(records, lost)
                    if len(records) < self.max_batch:
                        break
                while not self._events.empty():
                    writer.write_event(*self._events.get_nowait())
                now = time.monotonic()
                if now - self._last_sync_s >= self.sync_period_s:
                    writer.sync()
                    self._last_sync_s = now
                self._thread_cpu_s = time.thread_time() - cpu0
                if stopping:
                    return
                self._stop.wait(self.poll_period_s)
        except BaseException as error:  # noqa: BLE001 - reported by stop() and status()
            self._error = error
        finally:
            self._thread_cpu_s = time.thread_time() - cpu0
